#!/usr/bin/env bash
# Usage: tools/check_disk.sh DIR GIB
# Fails with a clear message when the filesystem holding DIR has less than GIB GiB free:
# the setup (a CUDA build of torch, Open3D) needs about 7.5 GB, and pip's own
# "No space left on device" comes minutes later and names no remedy.
set -euo pipefail
dir="${1:-.}"; need_gib="${2:-8}"
# the venv may not exist yet: measure the filesystem of its nearest existing parent
while [ ! -d "$dir" ]; do dir=$(dirname -- "$dir"); done
free_kib=$(df -Pk "$dir" | awk 'NR==2 {print $4}')
free_gib=$((free_kib / 1024 / 1024))
echo "disk: ${free_gib} GiB free on $(df -P "$dir" | awk 'NR==2 {print $6}') (setup needs about ${need_gib})"
if [ "$free_gib" -lt "$need_gib" ]; then
    echo "error: only ${free_gib} GiB free under $dir; the .venv needs about ${need_gib} GiB." >&2
    echo "       Free some space (old clones' .venv folders, /tmp/pytest-of-\$USER) and run again." >&2
    exit 1
fi
