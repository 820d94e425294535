"""The paint task's one feature: the percentage of the wall painted (its prediction: :mod:`.prediction`)."""

PAINT_FEATURES = ("painted",)
UNITS = {"painted": "%"}
