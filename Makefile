# Every target sets up what it needs: a fresh clone needs only python3 (3.11 or newer), make and
# gcc; everything else, the third-party engines' native libraries included, comes from PyPI into
# .venv/, and `make test` has .ci/tools.sh install valgrind, Java 17 and Maven (as root).
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed

PKG := antenna_servo
# The blocks' sources and build inputs; the controller's gains file is written on purpose by
# `python -m antenna_servo.validation.controller_design --write`, never by a target here.
FMU_SOURCES := $(wildcard $(PKG)/fmus/*.py $(PKG)/fmus/*/*.py $(PKG)/fmus/native/*.c \
                          $(PKG)/fmus/native/*.h $(PKG)/fmus/native/fmi2/*.h \
                          $(PKG)/fmus/native/fmi3/*.h) \
               $(PKG)/fmus/controller/controller_gains.json
# build/fmus/<block>.fmu for every block of fmus/blocks.py (the one list of them) and the variants;
# the stamp lists what the last build wrote, so a deleted FMU is rebuilt too
FMUS := build/fmus/.built
BUILT := $(shell cat $(FMUS) 2>/dev/null)
MISSING := $(filter-out $(wildcard $(BUILT)),$(BUILT))
# the FMI 3.0 edition of the same blocks and variants: build/fmus3/<block>.fmu, variants/
FMUS3 := build/fmus3/.built
BUILT3 := $(shell cat $(FMUS3) 2>/dev/null)
MISSING3 := $(filter-out $(wildcard $(BUILT3)),$(BUILT3))
SSP := build/antenna_servo.ssp
# the same components and parameter sets as an SSP 2.0 package, by default of the FMI 3.0
# edition (SSP2_FMUS: any folder of the six blocks' FMUs, FMI 2.0 or 3.0 or mixed)
SSP2 := build/antenna_servo_ssp2.ssp
SSP2_FMUS ?= build/fmus3
# the FMUs and the package to hand to others: each FMU carries its Python runtime (--portable)
PORTABLE := build/portable/fmus/.built
PORTABLE_SSP := build/portable/antenna_servo.ssp

# fmi-sim (the Rust FMI 3.0 host of the tests), built once by cargo into .tools/ (kept by
# `make clean`); building it needs libclang (.ci/tools.sh installs it)
FMI_SIM_VERSION := 0.7.0
FMI_SIM_ROOT := .tools/fmi-sim-$(FMI_SIM_VERSION)
export FMI_SIM_BIN := $(CURDIR)/$(FMI_SIM_ROOT)/bin/fmi-sim
CARGO ?= cargo

.PHONY: all venv fmus fmus3 fmi-sim ssp run test bench validate fuzz clean

all: fmus

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e ".[test]"
	touch $@

venv: $(STAMP)

fmus: $(STAMP) $(FMUS)

$(FMUS): $(FMU_SOURCES) $(STAMP) $(if $(MISSING),FORCE)
	$(PY) -m antenna_servo.fmus.build --out build/fmus
	ls build/fmus/*.fmu build/fmus/variants/*.fmu > $@

fmus3: $(STAMP) $(FMUS3)

$(FMUS3): $(FMU_SOURCES) $(STAMP) $(if $(MISSING3),FORCE)
	$(PY) -m antenna_servo.fmus.build --fmi 3 --out build/fmus3
	ls build/fmus3/*.fmu build/fmus3/variants/*.fmu > $@

FORCE:

fmi-sim: $(FMI_SIM_BIN)

$(FMI_SIM_BIN):
	.ci/tools.sh
	$(CARGO) install fmi-sim --version $(FMI_SIM_VERSION) --locked --root $(FMI_SIM_ROOT)

$(PORTABLE): $(FMU_SOURCES) $(STAMP)
	$(PY) -m antenna_servo.fmus.build --portable --out build/portable/fmus
	ls build/portable/fmus/*.fmu build/portable/fmus/variants/*.fmu > $@

test: fmus fmus3 $(SSP) $(SSP2) $(PORTABLE_SSP)
	.ci/tools.sh
	$(MAKE) --no-print-directory fmi-sim || echo "make test: fmi-sim was not built;" \
	    "tests/test_fmi_sim.py will fail" >&2
	$(PY) -m pytest -q

clean:
	rm -rf build results

# ---- system package (servo_package/, on the general SSP layer ssp/) ---------
SSP_SOURCES := $(wildcard $(PKG)/servo_package/*.py $(PKG)/ssp/*.py $(PKG)/ssp/schema/*/*.xsd \
                          $(PKG)/fmi/*.py) $(PKG)/fmus/blocks.py $(PKG)/fmus/controller/controller_gains.json

ssp: $(SSP) $(SSP2) $(PORTABLE_SSP)

# build/antenna_servo.ssp: the lean FMUs of build/fmus/ (this machine's venv; what the tests and
# `make run` use); build/portable/antenna_servo.ssp: the portable FMUs (to hand to others)
$(SSP): $(FMUS) $(SSP_SOURCES)
	$(PY) -m antenna_servo.servo_package.build --fmus build/fmus --out $(SSP)

# SSP 2.0: `make build/antenna_servo_ssp2.ssp SSP2_FMUS=<folder>` takes that folder's
# <block>.fmu (e.g. the FMI 3.0 editions); each component's types follow its FMU's version
$(SSP2): $(FMUS3) $(SSP_SOURCES) $(wildcard $(SSP2_FMUS)/*.fmu)
	$(PY) -m antenna_servo.servo_package.build --ssp 2.0 --fmus $(SSP2_FMUS) --out $@

$(PORTABLE_SSP): $(PORTABLE) $(SSP_SOURCES)
	$(PY) -m antenna_servo.servo_package.build --fmus build/portable/fmus --out $@

# ---- the paper's limit-cycle case (orchestrator/) ---------------------------
run: $(SSP)
	$(PY) -m antenna_servo.orchestrator run $(SSP) --parameter-set az --stop-time 40 \
	    --input position_command=step:3counts@0 \
	    --csv results/limit_cycle_az.csv --plot results/limit_cycle_az.png --summary

# the same FMUs and package on pythonfmu's stock binary: the benchmarks' baseline
STOCK_SSP := build/antenna_servo_stock.ssp
$(STOCK_SSP): $(FMU_SOURCES) $(SSP_SOURCES) $(STAMP)
	$(PY) -m antenna_servo.fmus.build --binary stock --out build/fmus_stock
	$(PY) -m antenna_servo.servo_package.build --fmus build/fmus_stock --out $@

bench: $(SSP) $(STOCK_SSP) $(PORTABLE_SSP)
	$(PY) -m antenna_servo.bench

# many more mutated inputs than the test suite runs (SEED=n CASES=n to vary)
fuzz: fmus
	$(PY) -m tests.fuzz_inputs --cases $${CASES:-20000} --seed $${SEED:-1}

# ---- validation (validation/): cross-checks, controller design, report -------
validate: $(SSP)
	$(PY) -m antenna_servo.validation --out results/validation
