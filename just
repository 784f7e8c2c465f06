#!/usr/bin/env bash
# `./just RECIPE`: the justfile's recipes with the `just` this project pins,
# installed on first use into .venv (PyPI's rust-just), so that a fresh
# machine needs only the Rust toolchain and Python 3. A `just` of your own
# runs the same recipes.
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
venv="$here/.venv"
if [ ! -x "$venv/bin/just" ]; then
    echo "first use: installing just 1.59.0 into .venv" >&2
    python3 -m venv "$venv"
    "$venv/bin/pip" install -q --disable-pip-version-check rust-just==1.59.0
fi
exec "$venv/bin/just" --justfile "$here/justfile" --working-directory "$here" "$@"
