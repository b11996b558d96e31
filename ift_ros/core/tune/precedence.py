"""Where each campaign setting comes from, stated once.

    shipped defaults  <  scenario file  <  parameters (--params-file, ros2 param set)  <  what a request names

Every campaign setting has a flat name (:func:`~ift_ros.core.declare.flat_declared` of
:class:`~ift_ros.core.tune.campaign.CampaignSettings`: ``iterations``, ``feedback.sb_db``, ``feedback.epsilon_db``,
...).
:func:`resolve` starts from the scenario's settings (which hold the declared default of every key the file leaves
out), lays the parameters and then the request over them, validates the result as one object, and says for every
name which of the four it came from. A request that leaves a field unset keeps what is below it: it never brings
back a shipped default over the user's scenario.
"""

from __future__ import annotations

from collections.abc import Mapping, Set
from dataclasses import dataclass
from typing import Any

from ift_ros.core.declare import BOUND, flat_declared, flat_values, from_flat
from ift_ros.core.tune.campaign import CampaignSettings, check_request_applies
from ift_ros.core.tune.ift import SensitivityBound
from ift_ros.errors import InvalidParameterError

DEFAULT, SCENARIO, PARAMETER, REQUEST = "default", "scenario", "parameter", "request"
SOURCES = (DEFAULT, SCENARIO, PARAMETER, REQUEST)
"""From lowest to highest precedence."""


def campaign_names() -> tuple[str, ...]:
    """Every campaign setting's flat name, in declaration order."""
    return tuple(f.name for f in flat_declared(CampaignSettings))


def campaign_values(settings: CampaignSettings) -> dict[str, Any]:
    """Flat name -> value (a bound as a :class:`~ift_ros.core.tune.ift.SensitivityBound`, arrays as lists)."""
    return flat_values(settings)


def _same(a: Any, b: Any) -> bool:
    if isinstance(a, list | tuple) and isinstance(b, list | tuple):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b, strict=True))
    if isinstance(a, bool) or isinstance(b, bool):
        return a is b
    return bool(a == b)


def with_values(settings: CampaignSettings, values: Mapping[str, Any]) -> CampaignSettings:
    """``settings`` with the flat ``values`` laid over it, validated as a whole.

    Raises
    ------
    InvalidParameterError
        Naming the flat name: an unknown one, or a value its declaration refuses.
    """
    flats = {f.name: f for f in flat_declared(CampaignSettings)}
    merged = campaign_values(settings)
    for name, v in values.items():
        f = flats.get(name)
        if f is None:
            raise InvalidParameterError(name, v, f"not a campaign setting ({', '.join(flats)})")
        if f.kind == BOUND and not isinstance(v, SensitivityBound):
            v = SensitivityBound.parse(v, name)
        merged[name] = v
    return from_flat(CampaignSettings, merged)  # type: ignore[no-any-return]


@dataclass(frozen=True)
class Resolved:
    """A campaign's settings and where each came from.

    Attributes
    ----------
    settings : CampaignSettings
    sources : mapping of str to str
        Flat name -> one of :data:`SOURCES`.
    """

    settings: CampaignSettings
    sources: Mapping[str, str]

    def report(self) -> dict[str, dict[str, Any]]:
        """Flat name -> ``{"value": plain data, "source": ...}``: what a response, an action result and a bag say
        the campaign ran with."""
        values = campaign_values(self.settings)
        out: dict[str, dict[str, Any]] = {}
        for name in campaign_names():
            v = values[name]
            out[name] = {"value": v.plain() if isinstance(v, SensitivityBound) else v, "source": self.sources[name]}
        return out

    def line(self, names: tuple[str, ...]) -> str:
        """``"feedback.sb_db 7.5 dB (scenario), ..."``: the named settings in one line, for messages."""
        values = campaign_values(self.settings)
        parts = []
        for name in names:
            v = values[name]
            shown = v.text() if isinstance(v, SensitivityBound) else f"{v:g}" if isinstance(v, float) else f"{v}"
            parts.append(f"{name} {shown} ({self.sources[name]})")
        return ", ".join(parts)


def resolve(
    scenario: CampaignSettings,
    scenario_keys: Set[str],
    *,
    parameters: Mapping[str, Any] | None = None,
    request: Mapping[str, Any] | None = None,
) -> Resolved:
    """The campaign's settings: ``scenario`` < ``parameters`` < ``request`` (flat names; see the module doc).

    ``scenario_keys`` are the dotted keys the scenario file sets (the rest are declared defaults). A parameter equal
    to the scenario's value is not an override; every name in ``request`` is one, whatever its value, and must be a
    setting the campaign's mode reads (:func:`~ift_ros.core.tune.campaign.check_request_applies`): the scenario and
    the parameters hold every setting, a request names only what its campaign uses.

    Raises
    ------
    InvalidParameterError
        Naming the setting: an unknown name, a value out of its declared range, a combination the settings refuse,
        a request's setting its mode does not read.
    """
    base = campaign_values(scenario)
    sources = {n: SCENARIO if n in scenario_keys else DEFAULT for n in base}
    over: dict[str, Any] = {}
    for name, v in (parameters or {}).items():
        if name not in base:
            raise InvalidParameterError(name, v, "not a campaign setting")
        if not _same(v, base[name]):
            over[name] = v
            sources[name] = PARAMETER
    for name, v in (request or {}).items():
        if name not in base:
            raise InvalidParameterError(name, v, "not a campaign setting")
        over[name] = v
        sources[name] = REQUEST
    settings = with_values(scenario, over) if over else scenario
    check_request_applies(settings.mode, request or {})
    return Resolved(settings, sources)
