#!/usr/bin/env bash
# Set up pbrl on a fresh Debian 12/13 machine: system packages (Vulkan loader + Mesa lavapipe >= 24.3
# when there is no NVIDIA GPU), the virtual environment at .venv/, torch 2.13.0, and pbrl with its
# test extra (which holds every other extra the demo and the suite use: serve, language, ai2thor,
# cluster; and pytest, ruff). Idempotent: a second run only checks a stamp and returns.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
VENV="$ROOT/.venv"
STAMP="$VENV/.pbrl-setup"
PYTHON="${PBRL_PYTHON:-python3}"
log() { echo "[pbrl setup] $*" >&2; }

have_nvidia() { command -v nvidia-smi >/dev/null 2>&1 && nvidia-smi -L >/dev/null 2>&1; }

as_root() {
  if [ "$(id -u)" -eq 0 ]; then "$@";
  elif command -v sudo >/dev/null 2>&1; then sudo "$@";
  else log "need root for: $*  (run as root or install sudo)"; exit 1; fi
}

# --- system packages -------------------------------------------------------------------------------
mesa_ok() {
  local v
  v="$(dpkg-query -W -f='${Version}' mesa-vulkan-drivers 2>/dev/null || true)"
  [ -n "$v" ] && dpkg --compare-versions "$v" ge 24.3 && dpkg-query -W libvulkan1 >/dev/null 2>&1
}

install_system_packages() {
  if have_nvidia; then
    log "NVIDIA GPU found: using its Vulkan driver (libvulkan1 only)"
    dpkg-query -W libvulkan1 >/dev/null 2>&1 || { as_root apt-get update -q; as_root env DEBIAN_FRONTEND=noninteractive apt-get install -y -q libvulkan1; }
    return
  fi
  if mesa_ok; then return; fi
  if ! command -v apt-get >/dev/null 2>&1; then
    log "no apt-get: install the Vulkan loader and Mesa lavapipe >= 24.3 by hand (SAPIEN renders through them)"; exit 1
  fi
  . /etc/os-release
  local pkgs="mesa-vulkan-drivers libvulkan1 libgl1 libglib2.0-0"
  if [ "${VERSION_CODENAME:-}" = "bookworm" ]; then
    log "Debian 12: Mesa lavapipe >= 24.3 comes from bookworm-backports"
    if ! grep -rqs "bookworm-backports" /etc/apt/sources.list /etc/apt/sources.list.d/; then
      echo "deb http://deb.debian.org/debian bookworm-backports main" | as_root tee /etc/apt/sources.list.d/bookworm-backports.list >/dev/null
    fi
    as_root apt-get update -q
    as_root env DEBIAN_FRONTEND=noninteractive apt-get install -y -q -t bookworm-backports mesa-vulkan-drivers libvulkan1
    as_root env DEBIAN_FRONTEND=noninteractive apt-get install -y -q libgl1 libglib2.0-0
  else
    as_root apt-get update -q
    as_root env DEBIAN_FRONTEND=noninteractive apt-get install -y -q $pkgs
  fi
  mesa_ok || { log "Mesa lavapipe >= 24.3 could not be installed (have: $(dpkg-query -W -f='${Version}' mesa-vulkan-drivers 2>/dev/null || echo none))"; exit 1; }
}

# Headless Chromium for the web interface's browser tests (Playwright drives Debian's chromium
# through its executablePath; without it those tests skip).
chromium_ok() { command -v chromium >/dev/null 2>&1; }

install_chromium() {
  if chromium_ok; then return; fi
  if ! command -v apt-get >/dev/null 2>&1; then
    log "no apt-get: install Chromium by hand for the pbrl serve browser tests (they skip without it)"; return
  fi
  as_root apt-get update -q
  as_root env DEBIAN_FRONTEND=noninteractive apt-get install -y -q chromium
}

# --- python ----------------------------------------------------------------------------------------
fingerprint() { cat "$ROOT/pyproject.toml" "$ROOT/scripts/setup.sh" "$ROOT/scripts/constraints.txt" | sha256sum | cut -d' ' -f1; }

install_python() {
  if [ ! -x "$VENV/bin/python" ]; then
    # the bounds of pyproject.toml's requires-python: SAPIEN 3.0.3 has wheels up to CPython 3.14
    "$PYTHON" -c 'import sys; assert (3, 11) <= sys.version_info[:2] < (3, 15), "pbrl needs Python 3.11-3.14 (SAPIEN wheels); set PBRL_PYTHON"' || exit 1
    if ! "$PYTHON" -m venv "$VENV" 2>/dev/null; then
      as_root apt-get update -q && as_root env DEBIAN_FRONTEND=noninteractive apt-get install -y -q python3-venv
      "$PYTHON" -m venv "$VENV"
    fi
  fi
  # --no-compile, then compileall on every core below: pip writes the .pyc files one at a time, which
  # was half of the set-up's 1.9 min on 2 cores (they are needed: where PYTHONDONTWRITEBYTECODE is set,
  # as on these machines, every process would otherwise compile what it imports, ~7 s each)
  local pip=("$VENV/bin/python" -m pip install -q --disable-pip-version-check --no-compile)
  if ! "$VENV/bin/python" -c 'import torch, sys; sys.exit(0 if torch.__version__.startswith("2.13.0") else 1)' 2>/dev/null; then
    log "installing torch 2.13.0"
    if [ -n "${PBRL_TORCH_INDEX:-}" ]; then
      "${pip[@]}" torch==2.13.0 --index-url "$PBRL_TORCH_INDEX"
    else
      "${pip[@]}" torch==2.13.0
    fi
  fi
  # the pinned versions (scripts/constraints.txt) where they resolve; a Python they have no wheels for
  # falls back to pyproject's ranges, said loudly: the figures' bytes are then not to be expected
  log "installing pbrl[test] (versions from scripts/constraints.txt)"
  if ! "${pip[@]}" -e "$ROOT[test]" -c "$ROOT/scripts/constraints.txt"; then
    log "WARNING: the pinned versions do not install on $("$VENV/bin/python" -V); installing pyproject's ranges instead (same-seed runs may not match the documented checkpoints)"
    "${pip[@]}" -e "$ROOT[test]"
  fi
  log "compiling the installed packages"
  # `|| true`: compileall exits 1 when a shipped file is not valid for this Python (torch ships a
  # 3.12-only test helper); what it could compile is compiled
  "$VENV/bin/python" -m compileall -q -j 0 "$("$VENV/bin/python" -c 'import sysconfig; print(sysconfig.get_paths()["purelib"])')" >/dev/null || true
}

if [ -f "$STAMP" ] && [ "$(cat "$STAMP")" = "$(fingerprint)" ] && { have_nvidia || mesa_ok; } \
   && { chromium_ok || ! command -v apt-get >/dev/null 2>&1; }; then
  exit 0
fi
install_system_packages
install_chromium
install_python
fingerprint > "$STAMP"
log "done: $VENV"
