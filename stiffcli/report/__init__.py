"""Reports: summaries, contact episodes and pictures."""

from stiffcli.report.summary import Episode, contact_episodes, settling_time, summarize_estimate

__all__ = ["Episode", "contact_episodes", "settling_time", "summarize_estimate"]
