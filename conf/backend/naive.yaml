# Naive CM backend: a Python loop over events (the readable oracle; tiny inputs only).
name: naive
# Motion model: iterative (warp through every flow map, docs/design.md §3) or linear (flow of the event's own bin).
motion: iterative
# The CM loss window (docs/design.md §4), used by training (schedule.window, schedule.base) and evdepth-eval alike:
# T, bins per loss window; base, the half-width in bins of the references an event contributes to.
window: 10
base: 5
