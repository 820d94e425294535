"""Wrong calls of cgda's public API, each of which mypy must reject (CI checks that it finds all 6 errors):
the types are complete enough that the type checker catches a wrong call before it runs."""

from cgda.dtw import dtw_cost
from cgda.execution import SearchSettings
from cgda.selection import dmf

dmf([], alpha="one")  # a list for a DemonstrationSet, a string for a float: 2 errors
dtw_cost("a", "b", band="wide")  # strings for arrays and for a band: 3 errors
SearchSettings(strategy="fte", n_waypoints="three")  # a string for a count: 1 error
