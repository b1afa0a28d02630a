"""The user's own demand (SUMO route files): find the vehicle the ego takes over (its route and
depart time) and write a copy of its route file without it, so that SUMO does not insert it."""

from __future__ import annotations

import os
import xml.etree.ElementTree as ET
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import sumolib.miscutils

from ..errors import SimulationError
from ..fileio import write_atomic


@dataclass(frozen=True)
class DemandVehicle:
    """A vehicle (or trip) of a route file: its id, the edges of its route (a trip's from, via
    and to edges when `full` is False), its depart time [s] and the file that holds it."""

    veh_id: str
    edges: tuple[str, ...]
    depart_s: float
    full: bool
    file: Path


def _parse(file: Path) -> ET.Element:
    try:
        return ET.parse(file).getroot()
    except (OSError, ET.ParseError) as exc:
        raise SimulationError(f"route file {file} cannot be read: {getattr(exc, 'strerror', None) or exc}") from None


def find_vehicle(route_files: Sequence[str | os.PathLike], veh_id: str) -> DemandVehicle:
    """The vehicle or trip `veh_id` of the route files; SimulationError when it is not there or
    has no route the ego can take (a flow's vehicles, a route distribution, a triggered depart)."""
    roots = [(Path(f), _parse(Path(f))) for f in route_files]
    routes = {r.get("id"): r.get("edges", "") for _f, root in roots for r in root.iter("route") if r.get("id")}
    for file, root in roots:
        for el in root:
            if el.tag not in ("vehicle", "trip") or el.get("id") != veh_id:
                continue
            try:
                depart = float(sumolib.miscutils.parseTime(el.get("depart", "")))
            except ValueError:
                raise SimulationError(f"vehicle {veh_id} in {file} departs {el.get('depart')!r}, not at a time: "
                                      "the ego can take over a vehicle with a numeric depart time") from None
            if el.tag == "trip" or (el.get("from") and el.get("to")):
                edges = (el.get("from"), *el.get("via", "").split(), el.get("to"))
                return DemandVehicle(veh_id, tuple(e for e in edges if e), depart, False, file)
            inline = el.find("route")
            text = inline.get("edges", "") if inline is not None else routes.get(el.get("route"), "")
            if not text.split():
                raise SimulationError(f"vehicle {veh_id} in {file} has no route of edges the ego can take over")
            return DemandVehicle(veh_id, tuple(text.split()), depart, True, file)
    names = ", ".join(str(f) for f, _root in roots) or "no route files"
    raise SimulationError(f"no vehicle or trip {veh_id!r} in {names} to take over")


def write_without(file: str | os.PathLike, veh_id: str, out_file: str | os.PathLike) -> None:
    """A copy of route file `file` without the vehicle or trip `veh_id` (atomically written)."""
    tree = ET.parse(file)
    root = tree.getroot()
    for el in list(root):
        if el.tag in ("vehicle", "trip") and el.get("id") == veh_id:
            root.remove(el)
    write_atomic(Path(out_file), lambda tmp: tree.write(tmp, encoding="UTF-8", xml_declaration=True))
