"""FMU sources (one pythonfmu slave per component) and the builder of FMUs and SSP files."""
