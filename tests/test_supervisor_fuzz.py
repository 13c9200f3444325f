"""The supervisor's API fuzzed from its own OpenAPI schema (schemathesis, in-process): every
operation, with the token and without, gets generated valid and invalid requests; none may
answer 5xx and every response must conform to the schema (status code, content type, body).
``make test`` runs a few examples per operation; ``make test-all`` over 1000 requests."""

import time

import pytest
import schemathesis
from hypothesis import HealthCheck, given, settings

from reefscout.supervisor.app import NewMission, Supervisor, create_app

from .test_supervisor import TOKEN, _auth

CHECKS = dict(excluded_checks=[
    # generated "negative" data the schema cannot express as invalid (e.g. any string is a
    # valid world name to the schema; the server answers 422 naming the choices)
    schemathesis.checks.negative_data_rejection,
    schemathesis.checks.positive_data_acceptance,
    # the guard answers 401 before FastAPI would (the schema lists 401 for every route)
    schemathesis.checks.ignored_auth,
    schemathesis.checks.missing_required_header,
    schemathesis.checks.unsupported_method,
])


@pytest.fixture(scope="module")
def api_schema(tmp_path_factory):
    sup = Supervisor(tmp_path_factory.mktemp("fuzz") / "s.sqlite", token=TOKEN, speed=50,
                     images=False)
    running = sup.create(NewMission(world="small", bandwidth_kbps=13.2, duration_s=20_000))
    done = sup.create(NewMission(world="small", bandwidth_kbps=13.2, duration_s=30))
    deadline = time.time() + 60
    while time.time() < deadline and (sup.store.mission(done)["status"] != "complete"
                                      or not sup.store.queries(running)):
        time.sleep(0.05)
    # the fuzz needs the missions to exist, not to fly: the running one paused (the fuzz may
    # resume it), the ones it creates in real time, so that no mission thread competes with
    # the requests for the interpreter
    sup.live[running].set_paused(True)
    sup.speed = 1.0
    app = create_app(sup, stream_s=0.2)
    yield schemathesis.openapi.from_asgi("/openapi.json", app)
    sup.shutdown()


def _fuzz(schema, examples: int, token: bool, derandomize: bool) -> dict[str, int]:
    """Generated requests for every operation, ``examples`` each at most, each sent in-process
    and validated; returns the number sent per operation (schemathesis' pytest plug-in does
    not run under this pytest, so the hypothesis tests are built here)."""
    sent: dict[str, int] = {}

    def fuzz_one(op) -> None:
        label = op.label
        sent[label] = 0

        @settings(max_examples=examples, deadline=None, derandomize=derandomize,
                  suppress_health_check=list(HealthCheck), database=None)
        @given(case=op.as_strategy())
        def run(case):
            sent[label] += 1
            case.call_and_validate(headers=_auth() if token else {}, **CHECKS)

        run()

    for result in schema.get_all_operations():
        fuzz_one(result.ok())
    return sent


@pytest.mark.parametrize("token", [True, False], ids=["token", "no-token"])
def test_fuzz_every_operation_briefly(api_schema, token):
    sent = _fuzz(api_schema, 8, token, derandomize=True)
    assert len(sent) >= 11 and min(sent.values()) >= 1, sent  # every operation was called


@pytest.mark.slow
@pytest.mark.parametrize("token", [True, False], ids=["token", "no-token"])
def test_fuzz_every_operation_at_length(api_schema, token):
    sent = _fuzz(api_schema, 100, token, derandomize=False)
    print(f"\n{sum(sent.values())} requests ({'with' if token else 'without'} the token): "
          f"{sent}")
    assert sum(sent.values()) >= 500  # >= 1000 over the two runs
