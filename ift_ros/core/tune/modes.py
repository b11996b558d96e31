"""What a campaign tunes: one typed mode, from which every list of choices (the request's, the CLI's, a scenario
file's) is derived.

A :class:`CampaignMode` is a ``str`` (``enum.StrEnum``): it compares, hashes and prints as its value, so the text of
a request or a file is one (``CampaignMode("autotune") is CampaignMode.AUTOTUNE``). Settings and results keep the
plain value (:data:`CAMPAIGN_MODES`), which every serialiser writes; code compares against the members, which a
typo cannot silently miss.
"""

from __future__ import annotations

from enum import StrEnum


class CampaignMode(StrEnum):
    """A campaign's mode."""

    FEEDBACK = "feedback"
    """Paper 1: the feedback parameters by IFT, each set gated on the measured FRF."""
    FEEDFORWARD = "feedforward"
    """Paper 2: the feedforward gains, linear in the error."""
    RIPPLE = "ripple"
    """The force-ripple compensation's coefficients."""
    COMBINED = "feedforward+feedback"
    """Paper 2's feedforward, paper 1's feedback, then the feedforward again."""
    AUTOTUNE = "autotune"
    """The FRF, the filters placed from it, then feedback and feedforward refinement."""

    @property
    def gated(self) -> bool:
        """Whether it changes the feedback loop: it measures the FRF first and gates every set on it."""
        return self in (CampaignMode.FEEDBACK, CampaignMode.COMBINED, CampaignMode.AUTOTUNE)


SINGLE_MODES = tuple(m.value for m in (CampaignMode.FEEDBACK, CampaignMode.FEEDFORWARD, CampaignMode.RIPPLE))
"""The modes a tuning step has (a campaign of one kind of step)."""
CAMPAIGN_MODES = tuple(m.value for m in CampaignMode)
"""Every mode a campaign may be asked for, in the order the interface lists them."""
GATED_MODES = tuple(m.value for m in CampaignMode if m.gated)
"""The modes that change the feedback loop (:attr:`CampaignMode.gated`)."""
