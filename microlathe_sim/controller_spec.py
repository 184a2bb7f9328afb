"""The controllers' names, decoded in one place: the registry and :class:`ControllerSpec`.

A controller's name is a small language: a base (``pi``, ``rm``, ``rm_adaptive``, ...) or a
user's class (``module:Name``), then wrappers around it, innermost first (``_ilc``, ``_dob``,
``_hc``, ``_r1``, ``_ff``, ``_ff_ilc`` after a base; ``+ilc``, ``+ff``, ``+ff+ilc``, ``+ccc``
after a user's class); ``ccc_`` before a base couples its two axes (cross-coupled contour
control, ``ccc_pi``). :meth:`ControllerSpec.parse` reads it once, at
the edge (the command line, a study spec, an experiment's argument); everything downstream
asks the spec (its settings families, label, colour, whether it may cut, whether it learns).
Pure data: importing this module loads neither scipy nor MuJoCo.

To add a controller: a class in ``controllers/``, a :class:`Base` entry in :data:`BASES` (its
factory, settings family, label, colour) and, if it has parameters, their names in the
settings registry (``microlathe_sim/settings.py``). A wrapper: a :class:`Wrapper` entry in
:data:`WRAPPERS` and its construction in ``experiments.closed_loop.build_controller``.
"""

from __future__ import annotations

from dataclasses import dataclass

from microlathe_sim.errors import MicrolatheError


@dataclass(frozen=True)
class Base:
    """A built-in controller.

    Attributes:
        factory: ``module:Class`` of its class (imported when it is built).
        family: the settings family its keyword arguments come from (``pi.*``, ``rm.*``), or
            None (no settings).
        label: its short name in legends and tables.
        colour: its colour in figures and recordings (hex RGB, matplotlib's tab10 and tab20).
        wrappers: the wrappers its offered names put around it (``pi_ilc``, ``rm_dob``, ...).
    """

    factory: str
    family: str | None
    label: str
    colour: str
    wrappers: tuple[str, ...] = ()


@dataclass(frozen=True)
class Wrapper:
    """A controller around another one.

    Attributes:
        family: the settings family of its own arguments (``ilc.*``, ``dob.*``), or None.
        label: what it adds to the base's label.
        colours: the colour of each ``base_wrapper`` name it makes.
        cuts: whether a cut (``microlathe machine``) may use it.
        learns: it learns over the periods of a periodic reference (a trajectory with a
            period; not a part program).
        two_axis: it couples the two axes of a path (the circle, a part program).
    """

    family: str | None
    label: str
    colours: dict
    cuts: bool = True
    learns: bool = False
    two_axis: bool = False


BASES: dict[str, Base] = {
    "pi": Base("controllers.pi:PI", "pi", "PI", "#1f77b4",
               ("ilc", "dob", "hc", "ff", "ff_ilc")),
    "rm": Base("controllers.reference_model:ReferenceModel", "rm", "RM eq. 12", "#d62728",
               ("ilc", "dob", "hc", "r1", "ff")),
    "none": Base("controllers.openloop:OpenLoop", None, "open loop", "#7f7f7f"),
    "rm_adaptive": Base("controllers.adaptive:AdaptiveReferenceModel", "rm", "adaptive RM",
                        "#8c564b"),
    "pi_adaptive": Base("controllers.adaptive:AdaptivePI", "pi", "adaptive PI", "#c49c94"),
}
"""The built-in controllers, by name."""

WRAPPERS: dict[str, Wrapper] = {
    "ilc": Wrapper("ilc", "+ILC", {"pi": "#17becf", "rm": "#e377c2", "pi_ff": "#9467bd"},
                   cuts=False, learns=True),
    "dob": Wrapper("dob", "+DOB", {"pi": "#393b79", "rm": "#bcbd22"}),
    "hc": Wrapper(None, "+HC", {"pi": "#6b6ecf", "rm": "#e7969c"}),
    "r1": Wrapper(None, "+R1", {"rm": "#ff7f0e"}),
    "ff": Wrapper("ff", "+FF", {"pi": "#2ca02c", "rm": "#98df8a"}),
    "ccc": Wrapper("ccc", "+CCC", {"pi": "#ffbb78", "rm": "#ff9896", "pi_ff": "#c5b0d5"},
                   two_axis=True),
}
"""The wrappers: iterative learning (``ilc``), a disturbance observer (``dob``), the drive's
hysteresis compensation (``hc``: the drive's per-cycle curve identified on the machine first,
``experiments.drive_curve``), the cutting-force rejection R1 of the paper's eq. 4 (``r1``, on a
cut only: it needs the cut's predicted forces), velocity and acceleration feedforward with
preview (``ff``, ``controllers.feedforward``) and cross-coupled contour control of the two axes
(``ccc``, ``controllers.contouring``: always the outermost, written as the prefix ``ccc_``)."""

CROSS_COUPLED = ("pi", "rm", "pi_ff")
"""The axis controllers ``ccc_`` is offered around (``ccc_pi``, ``ccc_rm``, ``ccc_pi_ff``)."""

USER_WRAPPERS = ("ff", "ilc", "ccc")
"""The wrappers a user's class takes after ``+`` (``ccc`` last)."""

OFFERED_ORDER = ("pi", "rm", "none", "pi_ilc", "rm_ilc", "rm_adaptive", "pi_dob", "rm_dob",
                 "pi_hc", "rm_hc", "pi_adaptive", "rm_r1", "pi_ff", "rm_ff", "pi_ff_ilc",
                 "ccc_pi", "ccc_rm", "ccc_pi_ff")


def _table() -> dict[str, tuple[str, tuple[str, ...]]]:
    """Every built-in name -> (its base, its wrappers innermost first)."""
    out = {b: (b, ()) for b in BASES}
    out.update({f"{b}_{chain}": (b, tuple(chain.split("_")))
                for b, base in BASES.items() for chain in base.wrappers})
    out.update({f"ccc_{inner}": (out[inner][0], (*out[inner][1], "ccc"))
                for inner in CROSS_COUPLED})
    return out


_TABLE = _table()


def _offered() -> tuple[str, ...]:
    order = {n: i for i, n in enumerate(OFFERED_ORDER)}
    return tuple(sorted(_TABLE, key=lambda n: order.get(n, len(order))))


NAMES: tuple[str, ...] = _offered()
"""Every built-in controller name, base and wrapped."""

USER_SYNTAX = "module:Name"


@dataclass(frozen=True)
class ControllerSpec:
    """A decoded controller name.

    Attributes:
        name: the name as given (``rm_dob``, ``mypkg.ctl:Mine+ilc``).
        base: the built-in base (a key of :data:`BASES`), or None for a user's class.
        user: ``module:Name`` of a user's class, or None.
        wrappers: the wrappers around the base, innermost first.
    """

    name: str
    base: str | None
    user: str | None = None
    wrappers: tuple[str, ...] = ()

    @classmethod
    def parse(cls, name: str, option: str = "--controller", *,
              cutting: bool = False) -> ControllerSpec:
        """Decode ``name``; one error naming ``option`` and the choices if it is none of them.
        ``cutting``: the name must be one a cut can run (no learning; ``rm_r1`` allowed)."""
        spec = cls._decode(name)
        choices = cutting_names() if cutting else trajectory_names()
        if spec is not None and not cutting and "r1" in spec.wrappers:
            raise MicrolatheError(f"{option}: {name} rejects a cut's forces (eq. 4): it runs "
                                  "in a cut, microlathe machine; here choose from "
                                  f"{', '.join(choices)}")
        if spec is None or (spec.user is None and name not in choices):
            raise MicrolatheError(f"{option}: unknown controller '{name}' (choose from "
                                  f"{', '.join(choices)}, or {USER_SYNTAX} for your own class)")
        if cutting and not spec.cuts:
            raise MicrolatheError(f"{option}: {name} learns over the periods of a periodic "
                                  "reference; a cut has none")
        return spec

    @classmethod
    def _decode(cls, name: str) -> ControllerSpec | None:
        if not isinstance(name, str):
            return None
        if ":" in name:
            user, plus, wrapper = name.partition("+")
            module, _, klass = user.partition(":")
            if not (module and klass.isidentifier()
                    and all(p.isidentifier() for p in module.split("."))):
                return None
            chain = tuple(wrapper.split("+")) if plus else ()
            if (any(w not in USER_WRAPPERS for w in chain) or len(set(chain)) < len(chain)
                    or "ccc" in chain[:-1]):
                return None
            return cls(name, None, user, chain)
        if name in _TABLE:
            base, wrappers = _TABLE[name]
            return cls(name, base, None, wrappers)
        return None

    @property
    def families(self) -> frozenset[str]:
        """The settings families this controller uses (``pi``, ``rm``, ``ilc``, ``dob``,
        ``ctl`` for a user's class)."""
        out = {"ctl"} if self.user else ({BASES[self.base].family} - {None})
        out |= {WRAPPERS[w].family for w in self.wrappers} - {None}
        return frozenset(out)

    @property
    def base_family(self) -> str | None:
        """The family of the innermost controller's own arguments."""
        return "ctl" if self.user else BASES[self.base].family

    @property
    def learns(self) -> bool:
        return any(WRAPPERS[w].learns for w in self.wrappers)

    @property
    def cuts(self) -> bool:
        return all(WRAPPERS[w].cuts for w in self.wrappers)

    @property
    def two_axis(self) -> bool:
        """It couples the two axes (cross-coupled contour control)."""
        return any(WRAPPERS[w].two_axis for w in self.wrappers)

    @property
    def hysteresis_compensated(self) -> bool:
        return "hc" in self.wrappers

    @property
    def needs_drive_curve(self) -> bool:
        """It uses the drive's curve identified on the machine (``hc``; ``ff`` unless
        ``ff.drive_curve=false``)."""
        return "hc" in self.wrappers or "ff" in self.wrappers

    @property
    def label(self) -> str:
        return label(self.name)

    @property
    def colour(self) -> str | None:
        return colour(self.name)


def trajectory_names() -> tuple[str, ...]:
    """The built-in names a trajectory or a program run offers (all but the cut's ``r1``)."""
    return tuple(n for n in NAMES if not n.endswith("_r1"))


def cutting_names() -> tuple[str, ...]:
    """The built-in names a cut offers (no learning)."""
    return tuple(n for n in NAMES
                 if (s := ControllerSpec._decode(n)) is not None and s.cuts)


def label(name: str) -> str:
    """The short name of a built-in controller (its name itself otherwise)."""
    spec = ControllerSpec._decode(name)
    if spec is None or spec.user:
        return name
    return BASES[spec.base].label.removesuffix(" eq. 12" if spec.wrappers else "") + "".join(
        WRAPPERS[w].label for w in spec.wrappers)


def colour(name: str) -> str | None:
    """The fixed colour of a built-in controller, or None."""
    spec = ControllerSpec._decode(name)
    if spec is None or spec.user:
        return None
    if not spec.wrappers:
        return BASES[spec.base].colour
    colours = WRAPPERS[spec.wrappers[-1]].colours
    return colours.get("_".join((spec.base, *spec.wrappers[:-1])), colours.get(spec.base))


def parse(name, option: str = "--controller", *, cutting: bool = False) -> ControllerSpec:
    """:meth:`ControllerSpec.parse`; a spec given is returned as it is."""
    if isinstance(name, ControllerSpec):
        return name
    return ControllerSpec.parse(name, option, cutting=cutting)
