# Naive CM backend: a Python loop over events (the readable oracle; tiny inputs only).
name: naive
