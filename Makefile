# Every target bootstraps .venv itself, so a fresh clone needs nothing but python3.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
PPMP := $(VENV)/bin/ppmp
STAMP := $(VENV)/.installed
EXTRAS ?= dev,ray,bench

.PHONY: venv test test-slow run bench-learning clean

venv: $(STAMP)

$(STAMP): pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -e '.[$(EXTRAS)]'
	touch $(STAMP)

test: $(STAMP)
	$(PY) -m pytest -q

test-slow: $(STAMP)
	$(PY) -m pytest -q -m slow

# One tracked run into the embedded store (./mlflow.db); override with e.g. AGENT=ppmp ENV=MountainCarContinuous-v0.
AGENT ?= ddpg
ENV ?= Pendulum-v1
EPISODES ?= 20
SEED ?= 0
run: $(STAMP)
	$(PPMP) run --agent $(AGENT) --env $(ENV) --episodes $(EPISODES) --seed $(SEED)

# Browse the runs: the MLflow UI on ./mlflow.db (TRACKING_URI=... for another store); Ctrl-C stops it.
.PHONY: ui
UI_PORT ?= 5000
ui: $(STAMP)
	$(PPMP) ui --port $(UI_PORT) $(if $(TRACKING_URI),--tracking-uri $(TRACKING_URI))

bench-learning: $(STAMP)
	$(PY) -m studies.bench_learning

clean:
	rm -rf $(VENV) *.egg-info
