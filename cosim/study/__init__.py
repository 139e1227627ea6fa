"""The UPFC study on the generic master: scenarios, slot fillings, the case runner, the monolithic reference,
metrics and accuracy, plots and the report."""
