# Every target bootstraps .venv itself, so a fresh clone needs nothing but python3.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
PPMP := $(VENV)/bin/ppmp
STAMP := $(VENV)/.installed
EXTRAS ?= dev,ray,bench,video,dashboard,docs

.PHONY: venv lint test test-slow dist run play grid teach bench bench-learning study dashboard results results-report docs docs-serve clean

venv: $(STAMP)

# constraints.txt pins what the package only bounds (torch), so this .venv resolves the same everywhere.
$(STAMP): pyproject.toml constraints.txt examples/ppmp-td3/pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -c constraints.txt -e '.[$(EXTRAS)]' -e examples/ppmp-td3
	touch $(STAMP)

# ruff (pyflakes, pycodestyle, import order, bugbear, pyupgrade, complexity) over everything, then mypy over the package
# (tests excluded); both configured in pyproject.toml. CI runs it before the tests.
lint: $(STAMP)
	$(VENV)/bin/ruff check .
	$(VENV)/bin/mypy

# Two pytest workers, one test file each at a time (module fixtures stay in one process): 772 tests in about 9 min
# on 2 cores (539 s at be55268 with the machine's grid paused; 473 s for 759 at 3b8e5bf on an idle machine).
TEST_WORKERS ?= 2
test: $(STAMP)
	$(PY) -m pytest -q -n $(TEST_WORKERS) --dist loadfile

test-slow: $(STAMP)
	$(PY) -m pytest -q -m slow

# The sdist and wheel of ppmp-harness into dist/ (build's isolated environment), checked by twine; CI runs it.
# tests/test_packaging.py installs a wheel into a clean venv and trains one episode with it.
dist: $(STAMP)
	rm -rf dist
	$(PY) -m build --outdir dist .
	$(VENV)/bin/twine check --strict dist/*

# One tracked run into the embedded store (./mlflow.db); override with e.g. AGENT=ppmp ENV=MountainCarContinuous-v0.
AGENT ?= ddpg
ENV ?= Pendulum-v1
EPISODES ?= 20
SEED ?= 0
run: $(STAMP)
	$(PPMP) run --agent $(AGENT) --env $(ENV) --episodes $(EPISODES) --seed $(SEED)

# Watch a run's trained policy: greedy episodes, their returns, a video (LOG=1 also attaches it to the run).
# make play RUN=<run id> [PLAY_EPISODES=3] [SEED=0] [VIDEO=play.mp4|play.gif] [LOG=1] [TRACKING_URI=...]
RUN ?=
VIDEO ?= play.mp4
PLAY_EPISODES ?= 3
LOG ?=
play: $(STAMP)
	@test -n "$(RUN)" || { echo "make play: set RUN=<run id> (ppmp run prints it; the MLflow UI shows it)" >&2; exit 2; }
	$(PPMP) play $(RUN) --episodes $(PLAY_EPISODES) --seed $(SEED) --video $(VIDEO) $(if $(LOG),--log) \
		$(if $(TRACKING_URI),--tracking-uri $(TRACKING_URI))

# A grid into ./mlflow.db (experiment = the file's name); resumable. E.g. make grid GRID=studies/paper.yaml JOBS=16
GRID ?= studies/quick.yaml
JOBS ?=
grid: $(STAMP)
	$(PPMP) grid $(GRID) $(if $(JOBS),-j $(JOBS))

# Browse the runs: the MLflow UI on ./mlflow.db (TRACKING_URI=... for another store); Ctrl-C stops it.
.PHONY: ui
UI_PORT ?= 5000
ui: $(STAMP)
	$(PPMP) ui --port $(UI_PORT) $(if $(TRACKING_URI),--tracking-uri $(TRACKING_URI))

# A human teaching session with the paper's protocol (demo, practice, 4 recorded runs); needs a display.
# make teach PARTICIPANT=P01 [TEACH_AGENT=pmp] [ENV=MountainCarContinuous-v0]
PARTICIPANT ?=
TEACH_AGENT ?= ppmp
teach: $(STAMP)
	$(PPMP) teach --agent $(TEACH_AGENT) --env $(ENV) --participant "$(PARTICIPANT)" --protocol paper --seed $(SEED)

# Loop steps/s vs the update limit per agent, and SB3's DDPG, measured in one run (writes bench/throughput.json).
bench: $(STAMP)
	mkdir -p bench
	$(PPMP) bench --agents ppmp pmp ddpg dcoach --envs Pendulum-v1 MountainCarContinuous-v0 LunarLanderContinuous-v3 \
		--json bench/throughput.json

# PPMP, PMP, DDPG (both settings) and D-COACH on Pendulum-v1 with the oracle (error 0): 3 seeds x 60 episodes.
bench-learning: $(STAMP)
	$(PY) -m studies.bench.learning --agents ppmp pmp ddpg ddpg-authors dcoach --seeds 0 1 2 --episodes 60 \
		--at 10 20 30 60

# The main job: run (or resume: finished cells are skipped) studies/$(PROFILE).yaml into ./mlflow.db, then
# write the figures and summary.md to $(FIGURES). PROFILE=paper: studies/paper.yaml, experiment `paper`.
# A grid with failed cells still gets its report (of the cells that finished); make then fails with the grid's status.
.PHONY: paper-figures report
PROFILE ?= quick
FIGURES ?= reports/figures
paper-figures: $(STAMP)
	$(PPMP) grid studies/$(PROFILE).yaml --experiment $(PROFILE); status=$$?; \
		$(PPMP) report --experiment $(PROFILE) --out $(FIGURES) && exit $$status

# The figures again from the runs already in the store (no training).
report: $(STAMP)
	$(PPMP) report --experiment $(PROFILE) --out $(FIGURES)

# Optuna sensitivity study of PPMP's N_Q x N_P (paper Fig. 5, top right), the small default: 3 x 3 grid,
# 2 seeds, 6,000-step budget, 2 worker processes on ./optuna.db; figures in reports/figures/sensitivity/.
study: $(STAMP)
	$(PPMP) study studies/sensitivity.yaml -j 2

# optuna-dashboard on the study's storage (./optuna.db, or STORAGE=...); prints the URL, Ctrl-C stops it.
DASHBOARD_PORT ?= 8080
STORAGE ?=
dashboard: $(STAMP)
	$(PPMP) study studies/sensitivity.yaml --dashboard --port $(DASHBOARD_PORT) $(if $(STORAGE),--storage $(STORAGE))

# The results record (docs/guide/results.md): each part of studies/results-*.yaml runs (or resumes) into ./mlflow.db,
# each cell joining docs/results/<part>/ as it finishes (--record: episodes.csv.gz, configs, provenance.json), then
# the part's report (figures, summary.md) from that record; then the sensitivity studies at the paper's 15,000
# steps (3 x 3 x 5 into docs/results/sensitivity-paper-s5/, the paper's 5 x 5 x 10 kept resumable in
# docs/results/sensitivity-paper/), one report over the analytic teachers' parts in docs/results/all/, the claims
# table docs/results/claims.md (rules v1 and v2; the LunarLander of the authors' teacher and env beside v3's), the
# verdicts that changed against docs/results/earlier/, and ppmp-bc's verdict (docs/results/ppmp-bc.md). At most
# about 30 hours on 2 cores by the dry runs (ppmp grid FILE --dry-run): 11 for the paper-scale parts, 2.8 and 7.7
# for the 200-episode parts, 3.2 for the paper's study, 5.5 for ppmp-bc's; RESULTS=results-pendulum-s10 runs one part.
ANALYTIC_PARTS ?= results-pendulum-s10 results-mountaincar-s10 results-lunarlander-500 results-lunarlander-errors-500
RESULTS ?= $(ANALYTIC_PARTS) results-lunarlander-authors results-authors-teachers results-pendulum-200 \
	results-mountaincar-200 results-ppmp-bc-pendulum-200 results-ppmp-bc-mountaincar-200 \
	results-ppmp-bc-lunarlander-authors
RESULTS_DIR ?= docs/results
results: $(STAMP)
	status=0; for p in $(RESULTS); do \
		$(PPMP) grid studies/$$p.yaml -j 2 --record $(RESULTS_DIR)/$$p || status=$$?; \
		$(PPMP) report --from $(RESULTS_DIR)/$$p --out $(RESULTS_DIR)/$$p --formats png --no-cache || status=$$?; \
	done; \
	$(PPMP) study studies/sensitivity-paper-s5.yaml -j 2 --out $(RESULTS_DIR)/sensitivity-paper-s5 || status=$$?; \
	$(PPMP) study studies/sensitivity-paper.yaml -j 2 --record $(RESULTS_DIR)/sensitivity-paper || status=$$?; \
	$(MAKE) results-report || status=$$?; exit $$status

# The combined report of the analytic teachers' parts (the authors' teacher parts have their own reports: pooling
# them would mix two teachers in one curve) and the claims table, into claims.md, the README, the docs home page
# and the results guide, again from the committed records (no training, no MLflow).
results-report: $(STAMP)
	@test -n "$(wildcard $(RESULTS_DIR)/results-*/episodes.csv.gz)" || { echo "make results-report: no records in $(RESULTS_DIR)/results-*/; run make results first" >&2; exit 2; }
	$(PPMP) report $(foreach p,$(ANALYTIC_PARTS),--from $(RESULTS_DIR)/$(p)) --out $(RESULTS_DIR)/all --formats png --no-cache
	$(PY) -m studies.claims_report --records $(RESULTS_DIR) --out $(RESULTS_DIR)/claims.md \
		--into README.md docs/index.md docs/guide/results.md \
		$(if $(wildcard $(RESULTS_DIR)/earlier/claims-verdicts*.csv),--compare $(sort $(wildcard $(RESULTS_DIR)/earlier/claims-verdicts*.csv)))
	$(PY) -m studies.ppmp_bc_verdict --records $(RESULTS_DIR) --out $(RESULTS_DIR)/ppmp-bc.md

# The docs site into site/ (mkdocs.yml; --strict: a broken link, anchor, include or API reference fails the
# build); docs-serve serves it at http://127.0.0.1:8000 with live reload.
docs: $(STAMP)
	$(VENV)/bin/mkdocs build --strict --site-dir site

docs-serve: $(STAMP)
	$(VENV)/bin/mkdocs serve

clean:
	rm -rf $(VENV) *.egg-info
