#!/bin/sh
# The image's entrypoint: the pastel CLI. `docker run IMAGE demo` runs `pastel demo`; a command that is a
# program on PATH (a Prefect worker's `prefect flow-run execute`, `python`, `bash`) runs as given, so Docker
# and Kubernetes work pools can start flow runs in this image.
set -e
case "${1:-}" in
  "" | -* | pastel) ;;
  *)
    case "$(command -v -- "$1" 2>/dev/null || true)" in
      /*) exec "$@" ;;
    esac
    ;;
esac
[ "${1:-}" = pastel ] && shift
exec pastel "$@"
