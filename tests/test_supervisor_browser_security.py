"""The supervisor's page in Chromium, attacked through every stored string it shows: mission
names, world names and labellers' names filled with script payloads never run (a
``window.__pwned`` trap stays unset, with the page's policy bypassed so that only its own
escaping stands in the way) and show as literal text.  Under the page's real policy it works
with no violation, and the token leaves the address bar for the tab's session storage."""

import time

import pytest

from reefscout.world import save_world
from reefscout.world.reef import generate_world, preset

from .test_supervisor import get, needs_chromium, post, supervisor_page

PAYLOADS = [
    '<img src=x onerror="window.__pwned=1">',
    "<script>window.__pwned=2</script>",
    '"><svg onload=window.__pwned=3>',
    "';window.__pwned=4;'",
    "<iframe srcdoc='<script>parent.__pwned=5</script>'>",
]
#: a world folder's name cannot hold '/', so its payload has none
WORLD_PAYLOAD = '<img src=x onerror="window.__pwned=6">'


@pytest.fixture(scope="module")
def payload_world(tmp_path_factory):
    world = generate_world(preset("small").replace(name="w"), 4)
    folder = tmp_path_factory.mktemp("worlds") / WORLD_PAYLOAD
    save_world(world, folder)
    return folder


def _fill_with_payloads(url: str) -> None:
    """A mission per payload on the payload world; every delivered query answered by a
    labeller named with a payload."""
    for i, p in enumerate(PAYLOADS):  # only the last is answered: the others end soon
        r = post(f"{url}/api/missions", json={
            "name": p[:64], "world": WORLD_PAYLOAD, "bandwidth_kbps": 13.2,
            "duration_s": 600 if i == len(PAYLOADS) - 1 else 60,
            "reward": "beta"})  # the thesis' model: queries from the first minute
        assert r.status_code == 201, r.text
    mid = len(PAYLOADS)  # the last one: the page shows it
    answered = 0
    for _ in range(300):
        for q in get(f"{url}/api/missions/{mid}/queries").json():
            if q["status"] == "delivered":
                who = PAYLOADS[answered % len(PAYLOADS)][:64]
                r = post(f"{url}/api/missions/{mid}/queries/{q['idx']}/answer",
                         json={"label": "not", "who": who})
                answered += r.status_code == 200
        if answered >= len(PAYLOADS):
            return
        time.sleep(0.1)
    raise AssertionError(f"only {answered} queries answered")


@needs_chromium
def test_stored_script_payloads_never_run_and_show_as_text(tmp_path, payload_world):
    with supervisor_page(tmp_path / "s.sqlite", "--world", str(payload_world),
                         "--no-new-mission", "--reward", "beta", bypass_csp=True) as (srv, page):
        _fill_with_payloads(srv.url)
        page.reload()
        page.wait_for_function(f"document.querySelectorAll('#history tr').length >= "
                               f"{len(PAYLOADS)}", timeout=60_000)
        page.click("#new-mission summary")
        page.wait_for_timeout(1500)  # images, layers and a refresh or two
        assert page.evaluate("window.__pwned") is None
        history = page.inner_text("#history")
        for p in PAYLOADS:
            assert p[:64] in history  # literally, as typed
        options = page.eval_on_selector_all("#mission-select option",
                                            "os => os.map(o => o.textContent)")
        assert all(any(p[:64] in o for o in options) for p in PAYLOADS)
        assert WORLD_PAYLOAD in page.eval_on_selector_all(
            "#nm-world option", "os => os.map(o => o.value)")
        # nothing was parsed into elements
        assert page.evaluate("document.querySelectorAll('#history img, #history script, "
                             "#history svg, #history iframe, select img, select svg').length") \
            == 0


@needs_chromium
def test_the_page_works_under_its_own_policy_and_keeps_the_token_out_of_the_address(tmp_path):
    with supervisor_page(tmp_path / "s.sqlite", "--reward", "beta", bypass_csp=False) as (
            srv, page):
        violations = []
        page.on("console", lambda m: violations.append(m.text)
                if "Content Security Policy" in m.text else None)
        page.reload()  # the token is in sessionStorage now; the listener sees every load
        assert "token" not in page.url
        assert page.evaluate("sessionStorage.getItem('reefscout-token')") is not None
        assert page.evaluate("localStorage.getItem('reefscout-token')") is None
        page.wait_for_selector(".answer-interesting", timeout=60_000)
        # the query's images arrive through fetch (they need the token) as blob: URLs
        page.wait_for_selector(".card img[src^='blob:']", timeout=30_000)
        first = int(page.locator(".card").first.get_attribute("data-idx"))
        page.click(".answer-interesting")
        page.wait_for_selector(f".card[data-idx='{first}']", state="detached", timeout=30_000)
        q = next(q for q in get(f"{srv.url}/api/missions/1/queries").json()
                 if q["idx"] == first)
        assert q["label"] == 1 and q["labeller"] == "browser"
        page.wait_for_timeout(1000)
        assert not violations, violations[:3]
        # a page that frames it, or a request under another Host, is refused
        r = get(srv.url + "/", headers={"Host": "evil.example"})
        assert r.status_code == 421
        assert "frame-ancestors 'none'" in get(srv.url + "/", headers={}).headers[
            "content-security-policy"]
