#!/usr/bin/env bash
# Run a command inside the stack's environment, bootstrapping it first when needed.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
if [ -z "${ARCHIMEDE_SKIP_BOOTSTRAP:-}" ]; then
  bash "$ROOT/scripts/bootstrap.sh" >&2
fi
set +u
# shellcheck disable=SC1091
. "$ROOT/scripts/env.sh"
set -u
exec "$@"
