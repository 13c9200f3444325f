"""The supervisor's web app (FastAPI): a page to watch missions and answer the robots' queries.

Read-only views are open; labelling and control need the server's token
(``Authorization: Bearer <token>``; 401 without one, 403 with a wrong one).  Request bodies are
pydantic models, so malformed requests get 422 with the offending field named.
"""

from __future__ import annotations

import asyncio
import json
import logging
import secrets
from dataclasses import asdict
from pathlib import Path
from typing import Literal

import cv2
import numpy as np
from fastapi import Depends, FastAPI, Header, HTTPException, Request, Response
from fastapi.responses import HTMLResponse, StreamingResponse
from pydantic import BaseModel, Field

from ..errors import InputError
from ..explore.link import BANDWIDTHS_BPS
from ..explore.mission import MissionConfig
from ..fleet import FleetConfig
from ..world.reef import PRESETS
from .live import LiveMission
from .store import Store

__all__ = ["Supervisor", "UnknownWorldError", "create_app"]

log = logging.getLogger(__name__)


class UnknownWorldError(InputError):
    """A mission names a world that is neither a preset nor one of the server's folders."""

PAGE = Path(__file__).with_name("page.html")


class Answer(BaseModel):
    """A supervisor's answer to one query."""

    label: Literal["interesting", "not", "unsure"]
    who: str = Field("supervisor", min_length=1, max_length=64)


class NewMission(BaseModel):
    name: str = Field("mission", min_length=1, max_length=64)
    #: a preset (booby, tektite, small) or the name of a world folder the server was given
    #: (``Supervisor.add_world``, ``reefscout serve --world FOLDER``); ``GET /api/worlds``
    world: str = Field("booby", min_length=1, max_length=64)
    world_seed: int = Field(2023, ge=0)
    seed: int = Field(0, ge=0)
    bandwidth_kbps: float = Field(3.3, gt=0, le=1000)
    duration_s: float = Field(1500.0, gt=0, le=20_000)
    selector: Literal["ebrm", "recent", "diversity", "every"] = "ebrm"
    #: several robots answered by one person (:mod:`reefscout.fleet`); 1: a single robot
    robots: int = Field(1, ge=1, le=8)
    #: what a fleet shares besides the supervisor: labels (and link), or labels and map
    sharing: Literal["labels", "all"] = "all"
    #: what the robots know of the habitats: ``truth`` (told the world's classes) or
    #: ``learned`` (their own perception pipelines' topics; a fleet's fused by CLEAR)
    semantics: Literal["truth", "learned"] = "truth"


class Supervisor:
    """The server's state: the store and the live missions."""

    def __init__(self, db: str | Path, *, token: str | None = None, speed: float = 20.0,
                 images: bool = True):
        self.store = Store(db)
        self.token = token or secrets.token_urlsafe(24)
        self.speed = float(speed)
        self.images = images
        self.live: dict[int, LiveMission] = {}
        #: world folders missions may name, by name (besides the presets)
        self.worlds: dict[str, Path] = {}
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
                    lm = LiveMission(self.store, row["id"], speed=self.speed, images=self.images)
                except InputError as e:
                    log.warning("mission %s not resumed: %s", row["id"], e)
                    self.not_resumed[row["id"]] = str(e)
                    continue
                self.live[row["id"]] = lm.start()
                ids.append(row["id"])
        return ids

    def create(self, spec: NewMission) -> int:
        if spec.world not in PRESETS and spec.world not in self.worlds:
            raise UnknownWorldError(f"unknown world {spec.world!r}; expected one of "
                                    f"{self.world_names()} (serve --world FOLDER adds one)")
        cfg = MissionConfig(duration_s=spec.duration_s, bandwidth_bps=spec.bandwidth_kbps * 1e3,
                            selector=spec.selector)
        config = asdict(cfg)
        if spec.world in self.worlds:
            config["world_dir"] = str(self.worlds[spec.world])
        if spec.semantics != "truth":
            config["semantics"] = spec.semantics
        if spec.robots > 1:
            config["fleet"] = asdict(FleetConfig(spec.robots, spec.sharing))
        mid = self.store.add_mission(spec.name, spec.world, spec.world_seed, spec.seed, config)
        self.live[mid] = LiveMission(self.store, mid, speed=self.speed,
                                     images=self.images).start()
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


def create_app(sup: Supervisor) -> FastAPI:
    app = FastAPI(title="reefscout supervisor",
                  description="Answer the robots' image queries during a mission.")

    def auth(authorization: str | None = Header(None)) -> None:
        if not authorization or not authorization.startswith("Bearer "):
            raise HTTPException(401, "labelling and control need the server's token: send "
                                "'Authorization: Bearer <token>'",
                                headers={"WWW-Authenticate": "Bearer"})
        if not secrets.compare_digest(authorization[7:], sup.token):
            raise HTTPException(403, "wrong token")

    def live(mid: int) -> LiveMission:
        lm = sup.live.get(mid)
        if lm is None:
            if sup.store.mission(mid) is None:
                raise HTTPException(404, f"no mission {mid}")
            raise HTTPException(409, f"mission {mid} is not running")
        return lm

    @app.get("/", response_class=HTMLResponse)
    def page() -> str:
        return PAGE.read_text()

    @app.get("/api/missions")
    def missions() -> list[dict]:
        return [{k: r[k] for k in ("id", "name", "world", "status", "sim_t", "found")}
                | {"robots": r["config"].get("fleet", {}).get("n_robots", 1)}
                for r in sup.store.missions()]

    @app.get("/api/worlds")
    def worlds() -> list[str]:
        """The worlds a new mission may name: the presets, then the server's folders."""
        return sup.world_names()

    @app.post("/api/missions", dependencies=[Depends(auth)], status_code=201)
    def new_mission(spec: NewMission) -> dict:
        try:
            return {"id": sup.create(spec)}
        except UnknownWorldError as e:
            raise HTTPException(422, str(e)) from None

    @app.get("/api/missions/{mid}/state")
    def state(mid: int) -> dict:
        return live(mid).state()

    @app.get("/api/missions/{mid}/queries")
    def queries(mid: int) -> list[dict]:
        if sup.store.mission(mid) is None:
            raise HTTPException(404, f"no mission {mid}")
        return sup.store.queries(mid)

    @app.get("/api/missions/{mid}/queries/{idx}/image")
    def image(mid: int, idx: int, kind: Literal["raw", "corrected"] = "raw") -> Response:
        data = sup.store.query_image(mid, idx, kind)
        if data is None:
            raise HTTPException(404, f"no image for query {idx} of mission {mid}")
        return Response(data, media_type="image/jpeg",
                        headers={"Cache-Control": "max-age=3600"})

    @app.get("/api/missions/{mid}/layer/{name}.png")
    def layer(mid: int, name: Literal["reward", "semantic", "truth"]) -> Response:
        return Response(_png(live(mid).layer(name), name), media_type="image/png",
                        headers={"Cache-Control": "no-store"})

    @app.post("/api/missions/{mid}/queries/{idx}/answer", dependencies=[Depends(auth)])
    def answer(mid: int, idx: int, body: Answer) -> dict:
        if sup.store.mission(mid) is None:
            raise HTTPException(404, f"no mission {mid}")
        label = {"interesting": 1, "not": 0, "unsure": None}[body.label]
        if not sup.store.answer(mid, idx, label, body.who):
            raise HTTPException(409, f"query {idx} is not awaiting an answer")
        lm = sup.live.get(mid)
        if lm is not None:
            lm.version += 1
        return {"ok": True}

    @app.post("/api/missions/{mid}/pause", dependencies=[Depends(auth)])
    def pause(mid: int) -> dict:
        live(mid).set_paused(True)
        return {"paused": True}

    @app.post("/api/missions/{mid}/resume", dependencies=[Depends(auth)])
    def resume(mid: int) -> dict:
        live(mid).set_paused(False)
        return {"paused": False}

    @app.get("/api/missions/{mid}/events")
    async def events(mid: int, request: Request) -> StreamingResponse:
        lm = live(mid)

        async def stream():
            last = -1
            while not await request.is_disconnected():
                if lm.version != last:
                    last = lm.version
                    yield f"data: {json.dumps(lm.summary())}\n\n"
                await asyncio.sleep(0.25)

        return StreamingResponse(stream(), media_type="text/event-stream",
                                 headers={"Cache-Control": "no-store"})

    @app.get("/api/info")
    def info() -> dict:
        return {"bandwidths_bps": BANDWIDTHS_BPS, "speed": sup.speed}

    return app
