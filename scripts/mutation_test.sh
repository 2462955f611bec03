#!/usr/bin/env bash
# By-hand mutation testing (not CI) of the codec, the decoders, the mapping, the merge and the
# metrics with mutmut 3.8.1, installed into its own virtual environment.
#
#   scripts/mutation_test.sh [MODULE ...]
#
# MODULE: files under src/ (default: src/codec/*.py src/mapping/*.py src/eval/*.py), e.g.
#   scripts/mutation_test.sh src/mapping/merge.py src/eval/iou.py
# Each module is tested by the tests that go with it (TESTS_FOR below); TESTS="..." overrides.
#
# The package is imported as `windowcount` from src/ (setuptools package-dir), which mutmut cannot
# follow, and the project's editable install would import the unmutated src/. So the script
# builds a work folder where `windowcount/` is a real folder (a copy of src/ with conf/ and
# checkpoints/ inside, as in the wheel) beside a copy of tests/, and runs mutmut there with an
# interpreter that sees the project's installed dependencies but not its editable install.
# Nothing in the checkout is changed.
#
# Environment: MUT_DIR (default /tmp/wc_mut: venv/ and work/), JOBS (parallel mutants, default
# the CPU count), PROJECT_VENV (default .venv of the checkout), FACADE_DATA_DIR (real data).
# Output: mutmut's summary, the surviving mutants, and a line "mutation score: K / N = P%"
# (killed, timed-out and segfaulted mutants count as killed; "no tests" mutants count as
# survivors). `cd $MUT_DIR/work && $MUT_DIR/venv/bin/mutmut show NAME` shows one mutant's diff.
set -euo pipefail

ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
MUT_DIR="${MUT_DIR:-/tmp/wc_mut}"
JOBS="${JOBS:-$(nproc)}"
PROJECT_VENV="${PROJECT_VENV:-$ROOT/.venv}"
MUTMUT_VERSION="3.8.1"
PY_SITE="$("$PROJECT_VENV/bin/python" -c 'import sysconfig; print(sysconfig.get_paths()["purelib"])')"
BASE_PY="$("$PROJECT_VENV/bin/python" -c 'import sys; print(sys._base_executable)')"

modules=("$@")
if [ ${#modules[@]} -eq 0 ]; then
  modules=()
  for f in "$ROOT"/src/codec/*.py "$ROOT"/src/mapping/*.py "$ROOT"/src/eval/*.py; do
    [ "$(basename "$f")" = "__init__.py" ] || modules+=("src/${f#"$ROOT"/src/}")
  done
fi

# tests that exercise each area (fast ones; the real-data ones skip without data)
tests_for() {
  case "$1" in
    src/codec/*) echo "tests/codec tests/test_properties.py tests/models/test_flip_tta.py" ;;
    src/mapping/*) echo "tests/mapping tests/test_rows.py tests/test_geometry.py tests/test_properties.py" ;;
    src/eval/*) echo "tests/eval tests/test_properties.py tests/test_geometry.py tests/postproc/test_nms.py" ;;
    *) echo "tests" ;;
  esac
}

# ---------------------------------------------------------------- mutmut's own venv
if [ ! -x "$MUT_DIR/venv/bin/mutmut" ]; then
  "$BASE_PY" -m venv "$MUT_DIR/venv"
  "$MUT_DIR/venv/bin/pip" install -q "mutmut==$MUTMUT_VERSION" "pytest==$("$PROJECT_VENV/bin/python" -c 'import pytest; print(pytest.__version__)')"
fi
# the project's dependencies (torch, numpy, ...) after mutmut's own; a path line in a .pth does
# not run the .pth files of that folder, so the editable install (src/ as windowcount) stays out
MUT_SITE="$("$MUT_DIR/venv/bin/python" -c 'import sysconfig; print(sysconfig.get_paths()["purelib"])')"
echo "$PY_SITE" > "$MUT_SITE/windowcount_project_deps.pth"

# ---------------------------------------------------------------- work folder
WORK="$MUT_DIR/work"
rm -rf "$WORK"
mkdir -p "$WORK"
cp -r "$ROOT/src" "$WORK/windowcount"
cp -r "$ROOT/conf" "$WORK/windowcount/conf"
cp -r "$ROOT/checkpoints" "$WORK/windowcount/checkpoints"
cp -r "$ROOT/tests" "$WORK/tests"
cp -r "$ROOT/benchmarks" "$WORK/benchmarks"  # some tests import it
find "$WORK" -name __pycache__ -prune -exec rm -rf {} +

only=""
selection=""
for m in "${modules[@]}"; do
  case "$m" in src/*.py) ;; *) echo "mutation_test.sh: $m: expected a .py file under src/" >&2; exit 2 ;; esac
  [ -f "$ROOT/$m" ] || { echo "mutation_test.sh: $m not found" >&2; exit 2; }
  only+="\"windowcount/${m#src/}\", "
  selection+=" $(tests_for "$m")"
done
selection="${TESTS:-$selection}"
sel_toml=""
for t in $(printf '%s\n' $selection | sort -u); do
  [ -e "$WORK/$t" ] && sel_toml+="\"$t\", "
done

cat > "$WORK/pyproject.toml" <<EOF
[tool.mutmut]
source_paths = ["windowcount"]
only_mutate = [${only%, }]
also_copy = ["benchmarks"]
pytest_add_cli_args_test_selection = [${sel_toml%, }]
pytest_add_cli_args = ["-p", "no:cacheprovider", "-q", "-x"]
process_isolation = "forkserver"   # torch is not fork-safe after use
use_git_change_detection = false

[tool.pytest.ini_options]
testpaths = ["tests"]
markers = ["slow: longer learning tests"]
EOF

echo "mutating: ${modules[*]}"
echo "tests:    ${sel_toml%, }"
cd "$WORK"
export NO_ALBUMENTATIONS_UPDATE=1 OMP_NUM_THREADS=1 MKL_NUM_THREADS=1
export FACADE_DATA_DIR="${FACADE_DATA_DIR:-$(cd "$ROOT/.." && pwd)/shared/data}"
export PYTHONDONTWRITEBYTECODE=1
# the copy must be the one imported (not the checkout's src/)
"$MUT_DIR/venv/bin/python" -c "import sys; sys.path.insert(0, '.'); import windowcount; assert windowcount.__file__.startswith('$WORK/'), windowcount.__file__"

start=$(date +%s)
"$MUT_DIR/venv/bin/mutmut" run --max-children "$JOBS" 2>&1 | tr '\r' '\n' | grep -v '^\s*$' | tail -n 5
echo "run took $(( $(date +%s) - start )) s"

"$MUT_DIR/venv/bin/mutmut" results --all true > "$WORK/results.txt" 2>&1 || true
python3 - "$WORK/results.txt" <<'EOF'
import collections, re, sys
counts = collections.Counter()
survivors = []
for line in open(sys.argv[1]):
    m = re.match(r"\s*(\S+): (.+)$", line.rstrip())
    if not m:
        continue
    name, status = m.group(1), m.group(2).strip()
    counts[status] += 1
    if status in ("survived", "no tests"):
        survivors.append(f"{status}: {name}")
killed = sum(v for k, v in counts.items() if k in ("killed", "timeout", "segfault"))
total = sum(v for k, v in counts.items() if k in ("killed", "timeout", "segfault", "survived", "no tests"))
print("statuses:", dict(counts))
print("\n".join(survivors))
if total:
    print(f"mutation score: {killed} / {total} = {100.0 * killed / total:.1f}%")
else:
    print("mutation score: no mutants tested")
EOF
