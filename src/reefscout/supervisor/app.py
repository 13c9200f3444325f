"""The supervisor's web app (FastAPI): a page to watch missions and answer the robots' queries.

Security model (:mod:`reefscout.supervisor.guard` does the checks before FastAPI reads a
request): every API call, reads included, needs the server's token (``Authorization: Bearer
<token>``; 401 without one, 403 with a wrong one), unless the server was started with
``public_read`` (then reads are open, answers and control still need it); only requests whose
``Host`` names this server are served; bodies over 64 kB are refused (413) unread.  Request
bodies and path parameters are bounded pydantic models, so a malformed request gets 422 with
the offending field named (never an echo of the input, never a 500).  Answers are idempotent:
the same label again is 200, another label 409, and a finished mission takes none (409).
"""

from __future__ import annotations

import asyncio
import json
import logging
import secrets
import threading
from dataclasses import asdict
from pathlib import Path
from typing import Annotated, Literal

import cv2
import numpy as np
from fastapi import Depends, FastAPI, HTTPException, Request, Response
from fastapi import Path as PathParam
from fastapi.exceptions import RequestValidationError
from fastapi.responses import HTMLResponse, StreamingResponse
from fastapi.security import HTTPBearer
from pydantic import AfterValidator, BaseModel, ConfigDict, Field

from ..errors import ConfigError, InputError
from ..explore.link import BANDWIDTHS_BPS
from ..explore.mission import MissionConfig
from ..fleet import FleetConfig
from ..world.reef import PRESETS
from .guard import MAX_BODY_BYTES, MIN_TOKEN_CHARS, Guard
from .live import CHECKPOINT_S, Busy, LiveMission
from .store import Store

__all__ = ["Supervisor", "UnknownWorldError", "create_app"]

log = logging.getLogger(__name__)


class UnknownWorldError(InputError):
    """A mission names a world that is neither a preset nor one of the server's folders."""


class TooManyMissionsError(InputError):
    """The server already runs :attr:`Supervisor.max_live` missions."""

HERE = Path(__file__).parent
#: the largest seed a mission takes (numpy seeds any size; SQLite stores 64-bit integers)
MAX_SEED = 2**32 - 1
#: the largest mission id or query index a path may name (SQLite's INTEGER is 64-bit)
MAX_ID = 2**53


def _text(v: str) -> str:
    """A name shown to people: no control characters and no lone surrogates (which cannot be
    stored as UTF-8)."""
    if any(0xD800 <= ord(ch) <= 0xDFFF or (ord(ch) < 32 and ch not in "\t") or ord(ch) == 127
           for ch in v):
        raise ValueError("must be printable text (no control characters or lone surrogates)")
    if not v.strip():
        raise ValueError("must not be blank")
    return v


Name = Annotated[str, Field(min_length=1, max_length=64), AfterValidator(_text)]
MissionId = Annotated[int, PathParam(ge=1, le=MAX_ID)]
QueryIdx = Annotated[int, PathParam(ge=0, le=MAX_ID)]


class Answer(BaseModel):
    """A supervisor's answer to one query."""

    model_config = ConfigDict(extra="forbid")
    label: Literal["interesting", "not", "unsure"]
    who: Name = "supervisor"


class NewMission(BaseModel):
    model_config = ConfigDict(extra="forbid")
    name: Name = "mission"
    #: a preset (booby, tektite, small) or the name of a world folder the server was given
    #: (``Supervisor.add_world``, ``reefscout serve --world FOLDER``); ``GET /api/worlds``
    world: Name = "booby"
    world_seed: int = Field(2023, ge=0, le=MAX_SEED)
    seed: int = Field(0, ge=0, le=MAX_SEED)
    bandwidth_kbps: float = Field(3.3, gt=0, le=1000, allow_inf_nan=False)
    duration_s: float = Field(1500.0, gt=0, le=20_000, allow_inf_nan=False)
    selector: Literal["ebrm", "recent", "diversity", "every"] = "ebrm"
    #: the robots' reward model (``MissionConfig.reward``): the learned shared prior
    #: (``hier``, the default) or the thesis' fixed flat one (``beta``)
    reward: Literal["hier", "beta"] = "hier"
    #: several robots answered by one person (:mod:`reefscout.fleet`); 1: a single robot
    robots: int = Field(1, ge=1, le=8)
    #: what a fleet shares besides the supervisor: labels (and link), or labels and map
    sharing: Literal["labels", "all"] = "all"
    #: what the robots know of the habitats: ``truth`` (told the world's classes),
    #: ``learned`` (their own perception pipelines' topics; a fleet's fused by CLEAR) or
    #: ``map`` (the topics of a surveyed map the server was given for this world:
    #: ``Supervisor.add_semantic_map``, ``reefscout serve --semantic-map``)
    semantics: Literal["truth", "learned", "map"] = "truth"


class Supervisor:
    """The server's state: the store and the live missions.

    ``parts``: optional ``callable(cfg: MissionConfig) -> dict`` of the robots' parts
    (``selector``, ``planner``, ``reward_model`` and, for single robots, ``extrapolator``;
    see :mod:`reefscout.explore.protocols`) for every mission this server runs, instead of
    the ones the configuration names; called afresh for each mission and on each resume, so
    a restarted server rebuilds the same robots.

    ``checkpoint_s``: wall seconds of flying between a mission's checkpoints, from which a
    restart resumes it instead of re-flying it (:mod:`reefscout.supervisor.mission_checkpoint`;
    0: none written or read; missions with ``parts`` have none)."""

    def __init__(self, db: str | Path, *, token: str | None = None, speed: float = 20.0,
                 images: bool = True, max_live: int = 16, parts=None, foxglove=None,
                 checkpoint_s: float = CHECKPOINT_S):
        if token is not None and len(token) < MIN_TOKEN_CHARS:
            raise ConfigError(f"the token has {len(token)} characters; at least "
                              f"{MIN_TOKEN_CHARS} are needed (leave it out for a random one)")
        if not speed > 0 or not np.isfinite(speed):
            raise ConfigError(f"speed must be a positive number of simulated seconds per wall "
                              f"second, got {speed}")
        if not checkpoint_s >= 0 or not np.isfinite(checkpoint_s):
            raise ConfigError(f"checkpoint_s must be a number of wall seconds >= 0 (0: no "
                              f"checkpoints), got {checkpoint_s}")
        self.checkpoint_s = float(checkpoint_s)
        if parts is not None and not callable(parts):
            raise ConfigError("parts must be a callable(cfg) -> dict of the robots' parts")
        self.parts = parts
        #: a :class:`~reefscout.field.foxglove_out.FoxgloveLog` the missions are shown on
        self.foxglove = foxglove
        self.store = Store(db)
        self.token = token or secrets.token_urlsafe(24)
        self.speed = float(speed)
        self.images = images
        #: at most this many missions run at once (each is a thread and its robots)
        self.max_live = int(max_live)
        self.live: dict[int, LiveMission] = {}
        #: world folders missions may name, by name (besides the presets)
        self.worlds: dict[str, Path] = {}
        #: world name -> the semantic map its ``semantics="map"`` missions fly on
        self.semantic_maps: dict[str, Path] = {}
        #: missions ``resume`` could not restart, with why
        self.not_resumed: dict[int, str] = {}

    def add_world(self, folder: str | Path, name: str | None = None) -> str:
        """Offer a world saved by ``reefscout world generate`` or ``world from-labels`` to new
        missions, under ``name`` (default: the folder's name); returns the name.  The folder
        is read once here, so a broken one is refused now, not when a mission starts."""
        from ..world.files import load_world

        folder = Path(folder).resolve()
        load_world(folder)
        name = name or folder.name
        if name in PRESETS:
            raise InputError(f"world name {name!r} is a preset's; give the folder another name")
        if len(name) > 64:
            raise InputError(f"world name {name!r} is longer than 64 characters")
        self.worlds[name] = folder
        return name

    def add_semantic_map(self, world: str, path: str | Path) -> Path:
        """Let missions on ``world`` (a preset or a name from :meth:`add_world`) fly on the
        topics of the semantic map at ``path`` (``reefscout survey map``, ``map build
        --world``; ``NewMission(semantics="map")``).  The map is read and checked against the
        world's grid here, so a wrong one is refused now; missions store its path and read it
        again when they start or resume."""
        from ..explore.sources import load_mission_map
        from ..world.files import load_world
        from ..world.reef import generate_world

        if world not in PRESETS and world not in self.worlds:
            raise UnknownWorldError(f"unknown world {world!r}; expected one of "
                                    f"{self.world_names()}")
        path = Path(path).resolve()
        w = generate_world(world, NewMission().world_seed) if world in PRESETS \
            else load_world(self.worlds[world])
        load_mission_map(path, w)
        self.semantic_maps[world] = path
        return path

    def world_names(self) -> list[str]:
        return [*PRESETS, *self.worlds]

    def resume(self) -> list[int]:
        """Restart every running or paused mission from the database.  A mission that cannot
        be restarted (its world folder is gone, say) stays in the database as it was, is
        logged and listed in ``not_resumed``; the others still start."""
        ids = []
        for row in self.store.missions():
            if row["status"] in ("running", "paused") and row["id"] not in self.live:
                try:
                    if "config_error" in row:
                        raise InputError(row["config_error"])
                    # the world now (a lost folder is reported here); the robots, their
                    # pipelines and the replay on the mission's thread
                    lm = LiveMission(self.store, row["id"], speed=self.speed,
                                     images=self.images, parts=self.parts,
                                     foxglove=self.foxglove,
                                     checkpoint_s=self.checkpoint_s).load_world()
                except Exception as e:  # one damaged mission must not stop the others
                    why = str(e) if isinstance(e, InputError) else \
                        f"its stored configuration cannot be used ({type(e).__name__}: {e})"
                    log.warning("mission %s not resumed: %s", row["id"], why)
                    self.not_resumed[row["id"]] = why
                    continue
                self.live[row["id"]] = lm.start()
                ids.append(row["id"])
        return ids

    def create(self, spec: NewMission) -> int:
        if spec.world not in PRESETS and spec.world not in self.worlds:
            raise UnknownWorldError(f"unknown world {spec.world!r}; expected one of "
                                    f"{self.world_names()} (serve --world FOLDER adds one)")
        cfg = MissionConfig(duration_s=spec.duration_s, bandwidth_bps=spec.bandwidth_kbps * 1e3,
                            selector=spec.selector, reward=spec.reward)
        config = asdict(cfg)
        if spec.world in self.worlds:
            config["world_dir"] = str(self.worlds[spec.world])
        if spec.semantics == "map":
            if spec.world not in self.semantic_maps:
                raise UnknownWorldError(
                    f"no semantic map for world {spec.world!r} (maps for: "
                    f"{sorted(self.semantic_maps) or 'none'}; serve --semantic-map adds one)")
            config["semantic_map"] = str(self.semantic_maps[spec.world])
        if spec.semantics != "truth":
            config["semantics"] = spec.semantics
        if spec.robots > 1:
            config["fleet"] = asdict(FleetConfig(spec.robots, spec.sharing))
        if sum(not lm.done for lm in self.live.values()) >= self.max_live:
            raise TooManyMissionsError(
                f"{self.max_live} missions are running; pause or finish one first")
        mid = self.store.add_mission(spec.name, spec.world, spec.world_seed, spec.seed, config)
        # built on its own thread: a learned fleet takes seconds to set up
        self.live[mid] = LiveMission(self.store, mid, speed=self.speed,
                                     images=self.images, parts=self.parts,
                                     foxglove=self.foxglove,
                                     checkpoint_s=self.checkpoint_s).start()
        return mid

    def shutdown(self) -> None:
        for lm in self.live.values():
            lm.stop()
        self.store.close()


def _png(layer: np.ndarray, kind: str) -> bytes:
    """Colour a map layer (row 0 at the bottom, as on every map in the package)."""
    a = np.flipud(layer)
    if kind == "reward":
        v = np.clip(a / max(float(a.max()), 1e-9), 0, 1)
        img = cv2.applyColorMap((v * 255).astype(np.uint8), cv2.COLORMAP_VIRIDIS)
    else:
        palette = np.array([[31, 119, 180], [255, 127, 14], [44, 160, 44], [214, 39, 40],
                            [148, 103, 189], [140, 86, 75], [227, 119, 194], [127, 127, 127],
                            [188, 189, 34], [23, 190, 207]], np.uint8)[:, ::-1]
        idx = a.astype(int)
        img = palette[np.clip(idx, 0, 9) % 10]
        img[idx < 0] = 40
    _ok, buf = cv2.imencode(".png", img)
    return buf.tobytes()


class Problem(BaseModel):
    """Why a request was refused."""

    detail: str | list[dict]


#: the refusals any route may answer with (documented in the API schema)
ERROR_RESPONSES = {
    400: {"model": Problem, "description": "a malformed request header"},
    401: {"model": Problem, "description": "no token"},
    403: {"model": Problem, "description": "a wrong token"},
    404: {"model": Problem, "description": "no such mission or query"},
    409: {"model": Problem, "description": "the mission or query is not in a state for this"},
    413: {"model": Problem, "description": f"a body over {MAX_BODY_BYTES} bytes"},
    421: {"model": Problem, "description": "a Host header this server does not answer to"},
    429: {"model": Problem, "description": "too many event streams"},
    503: {"model": Problem, "description": "the mission is busy (resuming); try again"},
}


class StreamSlots:
    """A cap on concurrent event streams, per client address and in total."""

    def __init__(self, per_client: int = 4, total: int = 64):
        self.per_client, self.total = per_client, total
        self._by: dict[str, int] = {}
        self._lock = threading.Lock()

    def take(self, client: str) -> bool:
        with self._lock:
            if sum(self._by.values()) >= self.total or self._by.get(client, 0) >= \
                    self.per_client:
                return False
            self._by[client] = self._by.get(client, 0) + 1
            return True

    def give(self, client: str) -> None:
        with self._lock:
            self._by[client] -= 1
            if not self._by[client]:
                del self._by[client]


def _validation_errors(exc: RequestValidationError) -> list[dict]:
    """Pydantic's errors without the offending input (which may be huge, NaN or not
    encodable): where, what and the error type only."""
    return [{"loc": [x if isinstance(x, int) else str(x) for x in e.get("loc", ())],
             "msg": str(e.get("msg", "")), "type": str(e.get("type", ""))}
            for e in exc.errors()]


def create_app(sup: Supervisor, *, public_read: bool = False, hosts: set[str] | None = None,
               max_body: int = MAX_BODY_BYTES, streams: StreamSlots | None = None,
               stream_s: float = 600.0):
    """The ASGI app: FastAPI behind :class:`~reefscout.supervisor.guard.Guard`.

    Parameters
    ----------
    sup : the server's state
    public_read : serve reads without the token (``serve --public-read``)
    hosts : the ``Host`` names served (:func:`~reefscout.supervisor.guard.host_names`);
        ``None``: any (for in-process clients)
    max_body : request-size limit (bytes)
    streams : the event-stream cap (default: 4 per client address, 64 in all)
    stream_s : an event stream ends after this many seconds (the page reconnects), so a
        slot is never held for ever
    """
    app = FastAPI(title="reefscout supervisor", docs_url=None, redoc_url=None,
                  description="Answer the robots' image queries during a mission.",
                  responses=ERROR_RESPONSES)
    app.state.supervisor = sup
    slots = streams or StreamSlots()
    # the guard checks the token before FastAPI sees a request; this only declares the
    # scheme in the API schema (so clients and the fuzzer know to send it)
    token = Depends(HTTPBearer(auto_error=False, description="the token the server printed"))

    @app.exception_handler(RequestValidationError)
    async def invalid(request: Request, exc: RequestValidationError) -> Response:
        body = json.dumps({"detail": _validation_errors(exc)}, ensure_ascii=True)
        return Response(body, status_code=422, media_type="application/json")

    def live(mid: int) -> LiveMission:
        lm = sup.live.get(mid)
        if lm is None:
            if sup.store.mission(mid) is None:
                raise HTTPException(404, f"no mission {mid}")
            raise HTTPException(409, f"mission {mid} is not running")
        return lm

    def static(name: str, media_type: str) -> Response:
        return Response((HERE / name).read_bytes(), media_type=media_type,
                        headers={"Cache-Control": "no-cache"})

    @app.get("/", response_class=HTMLResponse, include_in_schema=False)
    async def page() -> Response:
        return static("page.html", "text/html; charset=utf-8")

    @app.get("/page.js", include_in_schema=False)
    async def page_js() -> Response:
        return static("page.js", "text/javascript; charset=utf-8")

    @app.get("/page.css", include_in_schema=False)
    async def page_css() -> Response:
        return static("page.css", "text/css; charset=utf-8")

    reads = [token]

    @app.get("/api/missions", dependencies=reads)
    def missions() -> list[dict]:
        return [{k: r[k] for k in ("id", "name", "world", "status", "sim_t", "found")}
                | {"robots": r["config"].get("fleet", {}).get("n_robots", 1),
                   "resuming": r["id"] in sup.live and sup.live[r["id"]].resuming}
                for r in sup.store.missions()]

    @app.get("/api/worlds", dependencies=reads)
    async def worlds() -> list[str]:
        """The worlds a new mission may name: the presets, then the server's folders."""
        return sup.world_names()

    @app.post("/api/missions", dependencies=[token], status_code=201)
    def new_mission(spec: NewMission) -> dict:
        try:
            return {"id": sup.create(spec)}
        except TooManyMissionsError as e:
            raise HTTPException(429, str(e)) from None
        except UnknownWorldError as e:  # shaped as any other invalid field
            raise HTTPException(422, [{"loc": ["body", "world"], "msg": str(e),
                                       "type": "value_error"}]) from None

    @app.get("/api/missions/{mid}/state", dependencies=reads, response_class=Response,
             responses={200: {"content": {"application/json": {"schema": {"type": "object"}}},
                              "description": "the mission's state"}})
    async def state(mid: MissionId) -> Response:
        """The mission now (a snapshot at most 0.2 s old; ``resuming`` while it replays after
        a restart, with ``resume_progress``).  Never waits for the mission (so it runs on
        the event loop, not in the thread pool)."""
        return Response(live(mid).state_json(), media_type="application/json",
                        headers={"Cache-Control": "no-store"})

    @app.get("/api/missions/{mid}/queries", dependencies=reads)
    def queries(mid: MissionId) -> list[dict]:
        if sup.store.mission(mid) is None:
            raise HTTPException(404, f"no mission {mid}")
        return [q | {"value": None if q["value"] is None or not np.isfinite(q["value"])
                     else q["value"]} for q in sup.store.queries(mid)]

    @app.get("/api/missions/{mid}/queries/{idx}/image", dependencies=reads,
             response_class=Response,
             responses={200: {"content": {"image/jpeg": {}}, "description": "the image"}})
    def image(mid: MissionId, idx: QueryIdx,
              kind: Literal["raw", "corrected"] = "raw") -> Response:
        data = sup.store.query_image(mid, idx, kind)
        if data is None:
            raise HTTPException(404, f"no image for query {idx} of mission {mid}")
        return Response(data, media_type="image/jpeg",
                        headers={"Cache-Control": "private, max-age=3600"})

    @app.get("/api/missions/{mid}/layer/{name}.png", dependencies=reads,
             response_class=Response,
             responses={200: {"content": {"image/png": {}}, "description": "the map"}})
    def layer(mid: MissionId, name: Literal["reward", "semantic", "truth"]) -> Response:
        try:
            data = _png(live(mid).layer(name, wait_s=0.05), name)
        except Busy as e:
            raise HTTPException(503, str(e), headers={"Retry-After": "1"}) from None
        return Response(data, media_type="image/png", headers={"Cache-Control": "no-store"})

    @app.post("/api/missions/{mid}/queries/{idx}/answer", dependencies=[token])
    def answer(mid: MissionId, idx: QueryIdx, body: Answer) -> dict:
        """Answer a delivered query.  Idempotent: the same label again returns 200 (with
        ``repeated``); another label for an answered query, or any answer to a mission that
        is over, is 409."""
        if sup.store.mission(mid) is None:
            raise HTTPException(404, f"no mission {mid}")
        label = {"interesting": 1, "not": 0, "unsure": None}[body.label]
        outcome = sup.store.answer_query(mid, idx, label, body.who)
        if outcome == "conflict":
            raise HTTPException(409, f"query {idx} was already answered with another label")
        if outcome == "finished":
            raise HTTPException(409, f"mission {mid} is over; it takes no more answers")
        if outcome == "not-delivered":
            raise HTTPException(409, f"query {idx} is not awaiting an answer")
        lm = sup.live.get(mid)
        if lm is not None and outcome == "new":
            lm.version += 1
        return {"ok": True, "repeated": outcome == "same"}

    @app.post("/api/missions/{mid}/pause", dependencies=[token])
    def pause(mid: MissionId) -> dict:
        live(mid).set_paused(True)
        return {"paused": True}

    @app.post("/api/missions/{mid}/resume", dependencies=[token])
    def resume(mid: MissionId) -> dict:
        live(mid).set_paused(False)
        return {"paused": False}

    @app.get("/api/missions/{mid}/events", dependencies=reads, response_class=StreamingResponse,
             responses={200: {"content": {"text/event-stream": {}},
                              "description": "server-sent events"}})
    async def events(mid: MissionId, request: Request) -> StreamingResponse:
        """Server-sent events: the mission's summary whenever it changes (at most 4 streams
        per client address and 64 in all; 429 past that)."""
        lm = live(mid)
        client = request.client.host if request.client else "?"
        if not slots.take(client):
            raise HTTPException(429, "too many event streams open; close one (at most "
                                f"{slots.per_client} per client, {slots.total} in all)",
                                headers={"Retry-After": "5"})

        async def stream():
            last, end = -1, asyncio.get_running_loop().time() + stream_s
            try:
                while not await request.is_disconnected() and \
                        asyncio.get_running_loop().time() < end:
                    if lm.version != last:
                        last = lm.version
                        yield f"data: {json.dumps(lm.summary())}\n\n"
                    await asyncio.sleep(0.25)
            finally:
                slots.give(client)

        return StreamingResponse(stream(), media_type="text/event-stream",
                                 headers={"Cache-Control": "no-store"})

    @app.get("/api/info", dependencies=reads)
    async def info() -> dict:
        return {"bandwidths_bps": BANDWIDTHS_BPS, "speed": sup.speed,
                "public_read": public_read}

    return Guard(app, token=sup.token, hosts=hosts, public_read=public_read, max_body=max_body)
