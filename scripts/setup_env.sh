# Sourced by scripts/test.sh (and usable by hand: `source scripts/setup_env.sh`).
# Makes what the tests need available and exports where it is:
#   GSGTRACK_PYTHON  a Python with the pinned gtsam, numpy, Pillow, maturin and pytest
#                    (scripts/requirements.txt), in .venv/ unless GSGTRACK_PYTHON is
#                    already set; the Python package (python/) is built into it by
#                    scripts/test.sh.
# and installs a Vulkan driver for the wgpu backend's tests when there is none:
#   Mesa's lavapipe (software Vulkan) from mesa-vulkan-drivers + libvulkan1,
# and ffmpeg for the video-input tests (`run --video`) when it is missing.
# Outside CI a failed install only warns (the cross-check tests then say they
# are skipped); with CI=true it is an error.

_gsg_fail() {
    if [ "${CI:-}" = "true" ]; then
        echo "setup: $1" >&2
        return 1
    fi
    echo "setup: warning: $1 (the tests that need it will be skipped)" >&2
}

_gsg_setup_python() {
    if [ -n "${GSGTRACK_PYTHON:-}" ]; then
        return 0
    fi
    local venv="${GSGTRACK_VENV:-$PWD/.venv}"
    if [ ! -x "$venv/bin/python" ] || ! "$venv/bin/python" -c "import gtsam, numpy, PIL, maturin, pytest" 2>/dev/null; then
        echo "setup: creating $venv from scripts/requirements.txt" >&2
        python3 -m venv "$venv" || { _gsg_fail "python3 -m venv failed"; return; }
        "$venv/bin/pip" install --quiet --disable-pip-version-check -r scripts/requirements.txt \
            || { _gsg_fail "pip install -r scripts/requirements.txt failed"; return; }
    fi
    export GSGTRACK_PYTHON="$venv/bin/python"
}

_gsg_setup_vulkan() {
    if ldconfig -p 2>/dev/null | grep -q 'libvulkan\.so\.1' \
        && ls /usr/share/vulkan/icd.d/*.json >/dev/null 2>&1; then
        return 0
    fi
    echo "setup: installing a Vulkan driver (mesa-vulkan-drivers libvulkan1) for the wgpu tests" >&2
    local sudo=""
    if [ "$(id -u)" != 0 ]; then
        sudo="sudo -n"
    fi
    local install="$sudo apt-get install -y --no-install-recommends mesa-vulkan-drivers libvulkan1"
    # A fresh machine may have no package lists yet: update once and retry.
    { $install >/dev/null || { $sudo apt-get update >/dev/null && $install >/dev/null; }; } \
        || _gsg_fail "apt-get install mesa-vulkan-drivers libvulkan1 failed"
}

_gsg_setup_ffmpeg() {
    if command -v ffmpeg >/dev/null && command -v ffprobe >/dev/null; then
        return 0
    fi
    echo "setup: installing ffmpeg for the video-input tests" >&2
    local sudo=""
    if [ "$(id -u)" != 0 ]; then
        sudo="sudo -n"
    fi
    local install="$sudo apt-get install -y --no-install-recommends ffmpeg"
    { $install >/dev/null || { $sudo apt-get update >/dev/null && $install >/dev/null; }; } \
        || _gsg_fail "apt-get install ffmpeg failed"
}

_gsg_setup_python
_gsg_setup_vulkan
_gsg_setup_ffmpeg
