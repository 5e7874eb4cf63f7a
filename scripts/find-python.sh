#!/usr/bin/env bash
# Print the path of a Python 3.12 interpreter (the project needs 3.12: see
# docs/modeling.md, "Engine and versions"). Tries PATH, then pyenv's installed versions.
set -u
for c in python3.12 "$(command -v python3 || true)"; do
  [ -n "$c" ] || continue
  p=$(PYENV_VERSION= "$c" -c 'import sys; print(sys.executable if sys.version_info[:2]==(3,12) else "")' 2>/dev/null) || p=""
  [ -n "$p" ] && { echo "$p"; exit 0; }
done
for p in "${PYENV_ROOT:-$HOME/.pyenv}"/versions/3.12*/bin/python3.12 /usr/bin/python3.12 /usr/local/bin/python3.12; do
  [ -x "$p" ] && { echo "$p"; exit 0; }
done
echo "error: Python 3.12 not found (install it, e.g. 'apt-get install python3.12' or 'pyenv install 3.12')" >&2
exit 1
