# Every target makes its own virtual environment on first use: a fresh clone needs only
# python3 (>= 3.10) with venv and pip.
VENV    ?= .venv
PY      := $(VENV)/bin/python
STAMP   := $(VENV)/.installed-stamp

.PHONY: setup demo test browser bench lint clean bench-diagnose bench-diagnose-same

$(STAMP): pyproject.toml
	python3 -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -e '.[test]'
	touch $(STAMP)

setup: $(STAMP)

# The paper's Fig. 2: the forward ring, then the inverse design of Fig. 2(c) (a
# prediction: only the ring's swelling strain is calibrated) and its convergence plots;
# then the study of Table 1 and its table. `studyctl run` exits 4 there by design: with
# the assumed materials h = 2 mm cannot reach l_c = 20 mm (a result, marked in the table).
demo: $(STAMP)
	$(VENV)/bin/studyctl simulate studies/fig2b_forward.toml --output runs/fig2b_forward.h5
	$(VENV)/bin/studyctl design studies/fig2_fixed.toml --output runs/fig2_fixed.h5
	$(VENV)/bin/studyctl plot runs/fig2_fixed.h5
	$(VENV)/bin/studyctl run studies/table1.toml || [ $$? -eq 4 ]
	$(VENV)/bin/studyctl table runs/table1.h5 --csv runs/table1.csv --markdown runs/table1.md

# The whole suite (one worker process per core, pytest-xdist; the slow tests are handed
# out first-come so that no core idles at the end), then the kernel tests again with the
# JIT off, so that the kernels' Python source is what the NumPy references check (a numba
# miscompile would differ).
test: $(STAMP) browser
	$(PY) -m pytest -q -n auto --dist worksteal
	NUMBA_DISABLE_JIT=1 $(PY) -m pytest -q tests/fe/test_kernels.py tests/fe/test_contact.py

# Chromium and its driver for the dashboard's browser test (Debian's packages), installed
# when this runs as root (as CI does) and they are missing; the test skips without them.
browser:
	@if [ "$$(id -u)" = 0 ] && ! command -v chromedriver >/dev/null 2>&1 && \
	    command -v apt-get >/dev/null 2>&1; then \
	  echo "installing chromium and chromium-driver (apt-get) for the dashboard test"; \
	  export DEBIAN_FRONTEND=noninteractive; \
	  timeout 900 apt-get install -y -q chromium chromium-driver >/dev/null 2>&1 || \
	  { timeout 300 apt-get update -q >/dev/null 2>&1; \
	    timeout 900 apt-get install -y -q chromium chromium-driver >/dev/null 2>&1; } || \
	  echo "no chromium: the dashboard's browser test will skip"; \
	fi

bench: $(STAMP)
	$(PY) -m pip install -q -e '.[bench]'
	$(PY) bench/forward.py
	$(PY) bench/design.py
	$(PY) bench/study.py
	$(PY) bench/peer_skfem.py
	$(PY) bench/gripper_3d_vs_2d.py
	$(PY) bench/contact.py
	$(PY) bench/sensitivities.py
	$(PY) bench/scaling.py

# The diagnosis on recordings another code made (issue 13, the benchmark that counts):
# 7 effects x 2 seeds, truths from a hex27 slab 3x finer with each effect from its physics
# (bench/independent_truth.py, cached in runs/independent/), diagnosed with the default
# options; prints the confusion table, parameters against the truth, RMS after in sigma
# and the wall time per diagnosis (figures, not pass/fail).
bench-diagnose: $(STAMP)
	$(PY) bench/diagnose_independent.py --json runs/bench_diagnose_independent.json

# The same-code benchmark (issue 6): one recording per candidate plus a control, made by
# the candidates themselves on a finer quad9 mesh, diagnosed blind (about 15-20 minutes).
bench-diagnose-same: $(STAMP)
	$(PY) bench/diagnose.py --json runs/bench_diagnose.json

lint: $(STAMP)
	$(PY) -m compileall -q src plugins bench tests

clean:
	rm -rf $(VENV) runs build src/*.egg-info
