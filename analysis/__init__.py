"""Analysis of valvebench runs: archive reading, metrics, identification and reports."""
