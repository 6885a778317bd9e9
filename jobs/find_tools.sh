# Sourced by the jobs/ shell scripts, so that every script finds the evdepth commands alike:
#   evdepth_tool NAME   the path of NAME (evdepth-train, evdepth-bench, ...; python: one that imports evdepth):
#                       the one on PATH (an activated virtual env or another install), else the repository's
#                       .venv/bin/NAME; otherwise one line saying what to do, and a failure.
evdepth_repo="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
evdepth_tool() {
  local name="$1" found
  found="$(command -v "$name" 2>/dev/null || true)"
  if [ -n "$found" ] && { [ "$name" != python ] || "$found" -c "import evdepth" >/dev/null 2>&1; }; then
    echo "$found"
  elif [ -x "$evdepth_repo/.venv/bin/$name" ]; then
    echo "$evdepth_repo/.venv/bin/$name"
  else
    echo "jobs: $name (with evdepth installed) not found on PATH nor in $evdepth_repo/.venv:" \
      "activate the virtual env (. .venv/bin/activate) or install evdepth there (README)" >&2
    return 1
  fi
}
