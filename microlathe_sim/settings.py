"""Settings, parsed once: the typed :class:`Settings` of a run, from the registry of named
settings (:mod:`microlathe_sim.parameters`, re-exported here).

The command line (``--set NAME=VALUE``, ``--timestep``, ``--no-hysteresis``, ``--seed``) and a
study worker (a sample's values) build one :class:`Settings` at the edge; the layers below
(experiments, studies, machining) receive it and never parse or split names again. This module
sits above the machine and the servo loop (it builds their ``MachineParams`` and ``RunConfig``)
and below everything that runs experiments; it may import ``machine``, ``servo`` and ``errors``
(``machine`` and ``servo`` where they are used: the command line's ``--help`` reads the registry
without loading MuJoCo).

Each registry name says where its value goes:

* ``machine``: a :class:`~microlathe_sim.machine.MachineParams` field, applied to the ``MjSpec``
  before compiling (joint frictionloss, actuator gains, geom masses, numerics);
* ``run``: a :class:`~microlathe_sim.servo.RunConfig` field;
* ``pi`` / ``rm``: a keyword argument of the controller's constructor.

``servo.period_s`` sets the run's servo period and both controllers' ``period_s``.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field

from microlathe_sim import controller_spec
from microlathe_sim.errors import MicrolatheError
from microlathe_sim.parameters import (  # noqa: F401 - the registry, re-exported here
    REGISTRY,
    USER_PREFIX,
    Param,
    lookup,
    parse_assignments,
    registry_help,
)

TYPE_CHECKING = False  # (typing.TYPE_CHECKING without importing typing)
if TYPE_CHECKING:  # pragma: no cover
    from microlathe_sim.machine import Machine, MachineParams
    from microlathe_sim.servo import RunConfig


def _machine_params(**fields) -> MachineParams:
    from microlathe_sim.machine import MachineParams

    return MachineParams(**fields)


def _run_config(**fields) -> RunConfig:
    from microlathe_sim.servo import RunConfig

    return RunConfig(**fields)


CONTROLLER_TARGETS = ("pi", "rm", "ilc", "dob", "ff", "ccc", "ctl")


@dataclass(frozen=True)
class Settings:
    """Every setting of a run, checked and sorted once by where it goes.

    Attributes:
        values: the registry names given, with their checked values (what a run echoes).
        machine: the machine's parameters (a fresh machine is compiled with them).
        run: the run's settings (``duration_s`` is set by the experiment that runs).
        controllers: keyword arguments of each controller family (``pi``, ``rm``).
    """

    values: Mapping[str, object] = field(default_factory=dict)
    machine: MachineParams = field(default_factory=_machine_params)
    run: RunConfig = field(default_factory=_run_config)
    controllers: Mapping[str, Mapping[str, object]] = field(
        default_factory=lambda: {t: {} for t in CONTROLLER_TARGETS})

    @classmethod
    def parse(cls, items: Iterable[str], *, machine: MachineParams | None = None,
              params_file=None, **run_fields) -> Settings:
        """From ``NAME=VALUE`` strings (``--set``); ``machine`` and ``run_fields`` are the
        command's own options (``--timestep``, ``--seed``, ...), under the ``--set`` values.
        ``params_file``: a TOML file of settings (:func:`read_params_file`), applied before
        ``--set``, which wins."""
        values = read_params_file(params_file) if params_file else {}
        values.update(parse_assignments(items))
        return cls.from_values(values, machine=machine, **run_fields)

    @classmethod
    def from_values(cls, values: Mapping[str, object], *, where: str = "",
                    machine: MachineParams | None = None, **run_fields) -> Settings:
        """From registry names and values (numbers or text, e.g. a study's sample)."""
        checked = {name: lookup(name, where).parse(v, where) for name, v in values.items()}
        groups: dict[str, dict] = {"machine": {}, "run": dict(run_fields),
                                   **{t: {} for t in CONTROLLER_TARGETS}}
        for name, value in checked.items():
            p = lookup(name)
            groups[p.target][p.field] = value
        if "servo_period_s" in groups["run"]:
            for t in ("pi", "rm"):
                groups[t].setdefault("period_s", groups["run"]["servo_period_s"])
        if groups["run"].get("friction", "native") == "native":
            for name in ("guide.static_ratio", "guide.stribeck_velocity_mm_s"):
                if name in checked and not (name == "guide.static_ratio"
                                            and checked[name] == 1.0):
                    raise MicrolatheError(
                        f"{where or '--set '}{name} is simulated only by the Stribeck friction "
                        "mode: add sim.friction=stribeck (native friction has static = kinetic)")
        params = dataclasses.replace(machine or _machine_params(), **groups["machine"])
        run = _run_config(**{**groups["run"], "hysteresis": params.pzt_hysteresis})
        return cls(values=dict(checked), machine=params, run=run,
                   controllers=(
                       {t: dict(groups[t]) for t in CONTROLLER_TARGETS}))

    @property
    def changes_machine(self) -> bool:
        """True when the machine must be compiled with these settings (not the default)."""
        return self.machine != _machine_params()

    def with_run(self, **fields) -> Settings:
        """A copy with further run settings (seed, trace window, ...)."""
        return dataclasses.replace(self, run=dataclasses.replace(self.run, **fields))

    def load_machine(self, model_path=None, machine: Machine | None = None) -> Machine:
        """The machine these settings describe: ``machine`` reused when it has the same
        parameters, else the model at ``model_path`` compiled with them."""
        if machine is not None:
            if self.changes_machine and machine.params != self.machine:
                raise MicrolatheError("machine settings need a freshly loaded machine")
            return machine
        from microlathe_sim.machine import Machine

        return Machine.load(model_path, self.machine)

    def run_config(self, machine: Machine, duration_s: float) -> RunConfig:
        """The run's settings for ``duration_s`` on ``machine`` (its hysteresis switch)."""
        return dataclasses.replace(self.run, duration_s=duration_s,
                                   hysteresis=machine.params.pzt_hysteresis)

    def check_controller(self, controller: str, option: str = "--controller") -> None:
        """Refuse controller settings that the chosen controller would not use (``rm_r1``
        uses the ``rm`` ones; ``none`` uses none)."""
        controller = controller_spec.parse(controller, option)
        used = set(controller.families)
        for name in self.values:
            target = lookup(name).target
            if target in CONTROLLER_TARGETS and target not in used:
                owner = {"ilc": "pi_ilc or rm_ilc", "ctl": "module:Name", "ff": "pi_ff or rm_ff",
                         "ccc": "ccc_pi or ccc_rm"}.get(target, target)
                raise MicrolatheError(f"--set {name} applies to {option} {owner}, not "
                                      f"{controller.name}")

    def refuse_controller_settings(self, why: str) -> None:
        """Refuse every controller setting (a command that runs no controller of its own
        choosing); ``why`` ends the message."""
        for name in self.values:
            if lookup(name).target in CONTROLLER_TARGETS:
                raise MicrolatheError(f"--set {name}: {why}, so controller settings do not "
                                      "apply")

    def controller_kwargs(self, name) -> dict:
        """Keyword arguments of controller family ``name`` (``pi``, ``rm``, ``ilc``, ``dob``,
        ``ctl``); a controller (its name or spec, e.g. ``rm_ilc``) gives its base's."""
        if isinstance(name, str) and name in self.controllers:
            return dict(self.controllers[name])
        family = controller_spec.parse(name).base_family
        return dict(self.controllers.get(family, {})) if family else {}


def read_params_file(path) -> dict[str, object]:
    """The settings of a ``--params-file``: a TOML file whose keys are the registry's names,
    either quoted flat keys (``"guide.friction" = 0.25``) or tables (``[guide]`` then
    ``friction = 0.25``; dotted keys ``guide.friction = 0.25`` are the same table), both
    forms in one file if wished. A name given twice, an unknown name or a bad value is one
    error naming the file, the line and the name."""
    import re
    import tomllib
    from pathlib import Path

    from microlathe_sim.errors import decode_text
    from microlathe_sim.files import input_file, kind

    where = f"--params-file {path}"
    if kind(path) != "missing":  # a folder, FIFO or device said so (a missing file below)
        input_file(path, "--params-file")
    try:
        data = Path(path).read_bytes()
    except OSError as err:
        raise MicrolatheError(f"{where}: cannot read it ({err.strerror or err})") from None
    text = decode_text(data, where)
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        m = re.search(r"\(at line (\d+), column (\d+)\)", str(err))
        msg = re.sub(r"\s*\(at line \d+, column \d+\)", "", str(err))
        at = f":{m.group(1)}:{m.group(2)}" if m else ""
        raise MicrolatheError(f"{where}{at}: not TOML: {msg}") from None
    except RecursionError:
        raise MicrolatheError(f"{where}: not TOML this reads: arrays or tables nested too "
                              "deeply") from None
    except ValueError as err:  # an integer of more than 4300 digits
        raise MicrolatheError(f"{where}: a number too long "
                              f"({' '.join(str(err).split())[:80]})") from None
    lines = text.splitlines()

    def line_of(name: str) -> str:
        """``:LINE`` of ``name``'s key (flat, dotted or under its table), or ``""``."""
        table, _, leaf = name.rpartition(".")
        quoted = r"""^\s*(["']?)NAME\1\s*="""
        flat = re.compile(quoted.replace("NAME", re.escape(name)))
        header = re.compile(r"^\s*\[\s*" + re.escape(table) + r"\s*\]") if table else None
        key = re.compile(quoted.replace("NAME", re.escape(leaf)))
        inside = False
        for i, line in enumerate(lines, 1):
            if flat.match(line):
                return f":{i}"
            if line.lstrip().startswith("["):
                inside = bool(header and header.match(line))
            elif inside and key.match(line):
                return f":{i}"
        return ""

    out: dict[str, object] = {}

    def walk(table: dict, prefix: str) -> None:
        for key, value in table.items():
            name = f"{prefix}{key}"
            if isinstance(value, dict):
                walk(value, name + ".")
                continue
            if name in out:
                raise MicrolatheError(f"{where}{line_of(name)}: {name} is given twice (as a "
                                      "quoted key and in a table); give it once")
            at = f"{where}{line_of(name)}: "
            out[name] = lookup(name, at).parse(value, at)

    walk(doc, "")
    return out


def as_settings(settings: Settings | Mapping[str, object] | None) -> Settings:
    """``settings`` as :class:`Settings` (a mapping of registry names is parsed)."""
    if isinstance(settings, Settings):
        return settings
    return Settings.from_values(settings or {})
