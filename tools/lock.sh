#!/usr/bin/env bash
# Regenerate requirements/lock-pyXY.txt for every supported Python found on PATH,
# each from a clean venv installing requirements/requirements.in.
set -euo pipefail
cd "$(dirname "$0")/.."
for v in 3.10 3.11 3.12 3.13; do
  py=$(command -v "python$v" || true)
  [ -n "$py" ] || { echo "skip $v: python$v not found"; continue; }
  tmp=$(mktemp -d)
  "$py" -m venv "$tmp/venv"
  lock="requirements/lock-py${v/./}.txt"
  # Keep the versions of the current lock where they still fit; resolve afresh otherwise.
  if ! { [ -f "$lock" ] && "$tmp/venv/bin/pip" install --quiet --disable-pip-version-check \
           -r requirements/requirements.in -c "$lock"; }; then
    "$tmp/venv/bin/pip" install --quiet --disable-pip-version-check -r requirements/requirements.in
  fi
  { echo "# Lock for Python $v, generated from requirements.in by tools/lock.sh; used as pip constraints."
    "$tmp/venv/bin/pip" freeze --all | grep -v -E '^(pip|wheel)=='; } \
    > "$lock.new"
  mv "$lock.new" "$lock"
  rm -rf "$tmp"
  echo "wrote requirements/lock-py${v/./}.txt"
done
