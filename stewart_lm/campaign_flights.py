"""``stewart-lm campaign run``: every flight of a campaign (``campaign.Campaign.flights``) flown through the node
graph by ``stewart-lm run`` in a process of its own, each on a ROS domain no other running flight has, up to
``jobs`` at a time; resumable.

The folder holds ``index.json`` (the campaign and its points, each with its wind-on flight and its tare), the aero
file flown (``aero.yaml``), the manoeuvre files (``manoeuvres/``) and the flights: ``flights/<flight>.json`` its
state (``complete`` once its run ended 0 with a whole bag, else ``interrupted`` or ``failed``), the bag
``flights/<flight>/<manoeuvre>_<stamp>/bag`` and the run's output ``flights/<flight>.log``. Each flight's state
is written by its own runner only, so shards of one campaign (``shard``: every N-th flight) may fly on several
machines into one shared folder. Run again, a complete flight is not flown again (unless its motion or seed has
changed in the campaign file since); any other is flown from scratch. Ctrl-C (SIGINT, or SIGTERM) launches
nothing more and asks every running flight to stop (one SIGINT: ``stewart-lm run`` brings its platform home and
ends); those flights are left ``interrupted``.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from concurrent.futures import FIRST_COMPLETED, ThreadPoolExecutor, wait
from pathlib import Path

from .campaign import Campaign, write_manoeuvre

INDEX = "index.json"
MAX_DOMAIN = 232  # Fast DDS's highest domain id on localhost
INTERRUPTED = 130


def read_index(out: Path) -> dict:
    """The campaign folder's index with every flight's state under ``flights`` (empty where none is yet)."""
    path = out / INDEX
    index = json.loads(path.read_text()) if path.is_file() else {"points": {}}
    index["flights"] = {p.stem: json.loads(p.read_text()) for p in sorted((out / "flights").glob("*.json"))}
    return index


def write_json(path: Path, data: dict) -> None:
    """Written whole to a temporary file, then renamed over ``path``: an interruption leaves the old or the new
    (the temporary's name is the writer's own: several machines may write the same index)."""
    tmp = path.with_name(f"{path.name}.{os.getpid()}.{threading.get_ident()}.tmp")
    tmp.write_text(json.dumps(data, indent=1))
    tmp.replace(path)


def is_complete(out: Path, entry: dict | None) -> bool:
    """A flight recorded and whole: its run ended 0 and its bag is there with its metadata."""
    return bool(entry and entry.get("state") == "complete" and (out / entry["bag"] / "metadata.yaml").is_file())


def default_domains(jobs: int) -> list[int]:
    """ROS domains for ``jobs`` flights side by side: the ones after this process's ROS_DOMAIN_ID."""
    base = int(os.environ.get("ROS_DOMAIN_ID", "0") or 0)
    return [(base + i) % MAX_DOMAIN + 1 for i in range(jobs)]


def fly_campaign(campaign: Campaign, out: str | Path, jobs: int = 1, domains: list[int] | None = None,
                 say: Callable[[str], None] = print, shard: tuple[int, int] = (1, 1)) -> int:
    """Fly every flight of ``campaign`` not yet complete in ``out`` (``shard`` (k, n): only the k-th of every n);
    a line per flight. Exit code: 0 all of the shard complete, 1 a flight failed, 130 interrupted."""
    out = Path(out)
    (out / "flights").mkdir(parents=True, exist_ok=True)
    shutil.copyfile(campaign.aero, out / "aero.yaml")
    flights = {name: flight for i, (name, flight) in enumerate(campaign.flights().items())
               if i % shard[1] == shard[0] - 1}
    write_json(out / INDEX, {
        "campaign": campaign.name, "source": campaign.source, "aero": "aero.yaml", "tares": campaign.tares,
        "points": {p.name: {"axis": p.axis, "incidence": p.incidence, "amplitude": p.amplitude,
                            "frequencies": list(p.frequencies), "repeat": p.repeat, "on": f"{p.name}_on",
                            "tare": campaign.tare_of(p)} for p in campaign.points}})
    index = read_index(out)
    lock, stop = threading.Lock(), threading.Event()
    running: dict[str, subprocess.Popen] = {}
    todo = []
    for i, (name, flight) in enumerate(flights.items(), start=1):
        entry = index["flights"].get(name)
        if is_complete(out, entry) and (entry["motion"], entry["seed"]) == (flight["manoeuvre"], flight["seed"]):
            say(f"[{i}/{len(flights)}] {name}: already recorded ({entry['bag']})")
        else:
            todo.append((i, name, flight))
    jobs = max(1, min(jobs, len(todo) or 1))
    free = list(domains or default_domains(jobs))[:jobs]
    if len(free) < jobs:
        raise ValueError(f"{jobs} jobs need {jobs} ROS domains; given {free}")
    say(f"campaign {campaign.name}: {len(campaign.points)} points, {len(flights)} flights, {len(todo)} to fly, "
        f"{jobs} at a time on ROS domains {free}")

    def fly(i: int, name: str, flight: dict) -> None:
        with lock:
            if stop.is_set():
                return
            domain = free.pop()
        started = time.monotonic()
        try:
            folder = out / "flights" / name
            shutil.rmtree(folder, ignore_errors=True)
            manoeuvre = write_manoeuvre(flight["manoeuvre"], out / "manoeuvres" / f"{name}.yaml")
            args = [sys.executable, "-m", "stewart_lm.cli", "run", str(manoeuvre), "--aero", str(out / "aero.yaml"),
                    "--no-analyze", "--out", str(folder), "--balance-seed", str(flight["seed"]),
                    *(["--wind-off"] if flight["wind_off"] else [])]
            with open(out / "flights" / f"{name}.log", "w") as log:  # its own session: Ctrl-C reaches it once
                proc = subprocess.Popen(args, stdout=log, stderr=subprocess.STDOUT, start_new_session=True,
                                        env=dict(os.environ, ROS_DOMAIN_ID=str(domain)))
                with lock:
                    running[name] = proc
                code = proc.wait()
            bags = sorted(folder.glob("*/bag"))
            state = ("complete" if code == 0 and bags and (bags[-1] / "metadata.yaml").is_file() else
                     "interrupted" if code == INTERRUPTED or stop.is_set() else "failed")
            entry = {"state": state, "exit_code": code, "wind_off": flight["wind_off"], "seed": flight["seed"],
                     "motion": flight["manoeuvre"],
                     "points": flight["points"], "manoeuvre": str(manoeuvre.relative_to(out)),
                     "bag": str(bags[-1].relative_to(out)) if bags else None,
                     "wall_s": round(time.monotonic() - started, 1)}
            write_json(out / "flights" / f"{name}.json", entry)
            with lock:
                running.pop(name, None)
                index["flights"][name] = entry
                done = sum(is_complete(out, index["flights"].get(n)) for n in flights)
            say(f"[{i}/{len(flights)}] {name}: {state} in {entry['wall_s']:.0f} s ({done}/{len(flights)} complete)"
                + ("" if state == "complete" else f", see {out / 'flights' / (name + '.log')}"))
        finally:
            with lock:
                free.append(domain)

    def interrupt(signum, frame) -> None:
        if not stop.is_set():
            say("campaign: interrupted; launching nothing more, the running flights bring their platforms home")
        stop.set()
        with lock:
            for proc in running.values():
                if proc.poll() is None:
                    proc.send_signal(signal.SIGINT)

    handlers = {sig: signal.signal(sig, interrupt) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        with ThreadPoolExecutor(max_workers=jobs) as pool:
            pending = {pool.submit(fly, *job) for job in todo}
            while pending:
                finished, pending = wait(pending, timeout=0.5, return_when=FIRST_COMPLETED)
                for future in finished:
                    future.result()
    finally:
        for sig, handler in handlers.items():
            signal.signal(sig, handler)
    states = [index["flights"].get(name, {}).get("state") for name in flights]
    say(f"campaign {campaign.name}: {states.count('complete')}/{len(flights)} flights complete; index "
        f"{out / INDEX}, the flights' states in {out / 'flights'}/*.json")
    if stop.is_set():
        return INTERRUPTED
    return 0 if states.count("complete") == len(flights) else 1
