"""upfc-cosim co-simulation master, scenarios, metrics, plots, sweeps and CLI (knows FMUs only through FMI)."""
