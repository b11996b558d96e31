"""Campaign reports: PNG figures and one self-contained HTML page.

Build a :class:`CampaignRecord` (from an offline run with :meth:`CampaignRecord.from_campaign`, or from a bag)
and pass it to :func:`write_report`. Only :mod:`ift_ros.report.figures` imports matplotlib, and lazily.
"""

from __future__ import annotations

from ift_ros.report.html import write_report
from ift_ros.report.record import CampaignRecord

__all__ = ["CampaignRecord", "write_report"]
