"""dockbench.reports: HTML and PDF reports built from a run directory (store + summary)."""
