"""The numbers behind the outputs: contact episodes, per-estimator summaries, comparison metrics and
force tracking. Plain arrays in, plain values out; nothing here reads, writes or draws."""

from stiffcli.analysis.summary import Episode, contact_episodes, settling_time, summarize_estimate

__all__ = ["Episode", "contact_episodes", "settling_time", "summarize_estimate"]
