"""Vehicle models of the paper's class, each built from a compiled MJCF.

``load("hovercraft")`` finds ``models/hovercraft_scene.xml``; a path to any MJCF
works too. The MJCF names its nominal model in
``<custom><text name="mjtrack.vehicle" data="..."/></custom>``.
"""

from __future__ import annotations

import importlib
import pkgutil
from dataclasses import dataclass
from pathlib import Path

import mujoco

from ..support import _mjlog
from ..errors import ConfigError
from ..support.paths import is_file
from ..support.validate import model_numbers
from .base import VehicleModel
from .mjcf import compile_scene


def _discover() -> tuple[dict[str, type[VehicleModel]], dict[type, dict[str, type]]]:
    """Every model class in this package that reads itself from an MJCF (defines ``from_mujoco``), by
    its ``name``, and every other model of one of their hulls (defines ``variant_of``), by that class and
    its ``hydrodynamics``: adding a vehicle module is all the registration there is."""
    found, variants = {}, {}
    for info in pkgutil.iter_modules(__path__):
        module = importlib.import_module(f"{__name__}.{info.name}")
        for obj in vars(module).values():
            if isinstance(obj, type) and issubclass(obj, VehicleModel) and obj.__module__ == module.__name__:
                if "from_mujoco" in vars(obj):
                    found[obj.name] = obj
                if "variant_of" in vars(obj):
                    variants.setdefault(obj.variant_of, {})[obj.hydrodynamics] = obj
    return dict(sorted(found.items())), variants


#: Nominal-model classes by the name an MJCF declares (or a scenario's ``vehicle_type``), and the
#: models of other hydrodynamics for the same hull, by the class they stand in for.
VEHICLES, VARIANTS = _discover()


def hydrodynamics(model: VehicleModel) -> tuple[str, ...]:
    """The values ``controller.model.hydrodynamics`` takes for ``model``: its own, then its variants'
    (none for a model without a choice)."""
    others = VARIANTS.get(type(model), {})
    return (model.hydrodynamics, *others) if others else ()


def with_hydrodynamics(model: VehicleModel, kind: str, mjmodel: mujoco.MjModel) -> VehicleModel:
    """``model``, or its variant of hydrodynamics ``kind`` made from it and the compiled ``mjmodel``."""
    return model if kind == model.hydrodynamics else VARIANTS[type(model)][kind].variant(model, mjmodel)

def models_dir() -> Path:
    """The shipped MJCF files; override with MJTRACK_MODELS (``mjtrack.support.shipped``)."""
    from ..support.shipped import models_dir as shipped_models

    return shipped_models()


@dataclass
class LoadedVehicle:
    """A compiled MJCF scene and the nominal model read from it."""

    name: str
    path: Path
    mjmodel: mujoco.MjModel
    model: VehicleModel


def resolve(name_or_path: str) -> Path:
    """The scene file for a shipped vehicle name, or the given MJCF path."""
    p = Path(name_or_path)
    if p.suffix == ".xml":
        if not is_file("vehicle", p):
            raise ConfigError("vehicle", f"no such MJCF file: {p}")
        return p
    d = models_dir()
    if not d.is_dir():
        raise ConfigError("vehicle", f"the models directory {d} does not exist (check MJTRACK_MODELS); a vehicle can "
                                     "also be given as a path to an .xml file")
    scene = d / f"{name_or_path}_scene.xml"
    if not is_file("vehicle", scene):
        shipped = sorted(f.name[: -len("_scene.xml")] for f in d.glob("*_scene.xml"))
        names = ", ".join(shipped) if shipped else f"(none: {d} has no *_scene.xml)"
        raise ConfigError("vehicle", f"expected one of {names} or a path to an .xml file, got {name_or_path!r}")
    return scene


def declared_name(mjmodel: mujoco.MjModel) -> str | None:
    """The nominal-model name the MJCF declares in its custom text ``mjtrack.vehicle``, if any."""
    tid = mujoco.mj_name2id(mjmodel, mujoco.mjtObj.mjOBJ_TEXT, "mjtrack.vehicle")
    if tid < 0:
        return None
    adr, size = mjmodel.text_adr[tid], mjmodel.text_size[tid]
    return bytes(mjmodel.text_data[adr: adr + size - 1]).decode()


def load(name_or_path: str, vehicle_type: str | None = None) -> LoadedVehicle:
    """Compile a vehicle's MJCF and read its nominal model from it.

    The nominal model is the one the MJCF declares (``mjtrack.vehicle``) or, for a third-party
    MJCF that declares none (a Menagerie model), the scenario's ``vehicle_type``.
    """
    path = resolve(name_or_path)
    with _mjlog.collected() as warned:  # else a warning while compiling lands in ./MUJOCO_LOG.TXT
        try:
            mjmodel = compile_scene(path)  # a copy of this process's compile, when its sources are unchanged
        except ConfigError:  # a ValueError too, but already the line to show: a file of the scene refused
            raise
        except ValueError as exc:
            why = "; ".join([str(exc).splitlines()[0], *(w.strip() for w in warned)])
            raise ConfigError("vehicle", f"MuJoCo could not load {path}: {why}") from None
    model_numbers(mjmodel, path)
    declared = declared_name(mjmodel)
    known = ", ".join(VEHICLES)
    if vehicle_type is not None and vehicle_type not in VEHICLES:
        raise ConfigError("vehicle_type", f"expected one of {known}, got {vehicle_type!r}")
    if declared is not None and declared not in VEHICLES:
        raise ConfigError("vehicle", f"the MJCF declares mjtrack.vehicle={declared!r}; known: {known}")
    if declared is not None and vehicle_type is not None and declared != vehicle_type:
        raise ConfigError("vehicle_type", f"{vehicle_type!r} contradicts the MJCF's mjtrack.vehicle={declared!r}")
    name = vehicle_type or declared
    if name is None:
        raise ConfigError("vehicle_type", f"{path.name} declares no mjtrack.vehicle: name its type, one of {known}")
    return LoadedVehicle(name, path, mjmodel, VEHICLES[name].from_mujoco(mjmodel))
