# granval: make-style entry points. `make main` is the main job on the small default scene, `make test` the tests.
# Everything runs inside the project's own virtual environment, .venv/ (made by $(PYTHON) -m venv), so a system
# Python that refuses pip (Debian's PEP 668 "externally-managed-environment") is only used to create it.
PYTHON ?= python3
VENV ?= .venv
VENV_PYTHON ?= $(VENV)/bin/python
PIP ?= $(VENV_PYTHON) -m pip
RUNS ?= runs
# the install is redone only when pyproject.toml's content changes (its checksum names the stamp)
INSTALLED := $(VENV)/.installed-$(firstword $(shell cksum pyproject.toml))
GRANVAL ?= $(VENV)/bin/granval
# the engines' and the report's programs, as files: a rule waits for one by naming it (apt installs a missing one)
LIGGGHTS_BIN ?= $(or $(shell command -v liggghts),/usr/bin/liggghts)
REPORT_TOOLS ?= $(or $(shell command -v chromium),/usr/bin/chromium) $(or $(shell command -v pdftoppm),/usr/bin/pdftoppm)
# what every rule that runs granval waits for (order-only, see the end of this file): the install and LIGGGHTS,
# when granval is the venv's own (the tests pass GRANVAL="python -m granval.cli" and install nothing)
READY := $(if $(filter $(VENV)/bin/granval,$(GRANVAL)),$(INSTALLED) $(LIGGGHTS_BIN))
# the command that starts each run and each settling: empty runs it here; on a cluster, inside an allocation,
# `make -j64 publish RUN_LAUNCHER="srun -n1 -c16"` gives each its own 16 cores
RUN_LAUNCHER ?=

.PHONY: main install venv install-liggghts demo test test-fast clean

install: $(INSTALLED)
venv: $(VENV_PYTHON)

# Debian and Ubuntu ship venv's pip (ensurepip) separately: python3-venv, installed with apt where it is missing
$(VENV_PYTHON):
	$(PYTHON) -m venv $(VENV) || { rm -rf $(VENV) && apt-get update -qq && \
	  apt-get install -y -qq --no-install-recommends python3-venv && $(PYTHON) -m venv $(VENV); }

$(INSTALLED): | $(VENV_PYTHON)
	$(PIP) install -q -e '.[test]'
	rm -f $(VENV)/.installed-* && touch $@

# LIGGGHTS (Debian's 3.8.0) is the second engine; the tests need it.
install-liggghts: $(LIGGGHTS_BIN)
$(LIGGGHTS_BIN):
	apt-get update -qq && apt-get install -y -qq --no-install-recommends liggghts

# The main job on a fresh machine: install everything, then the Appendix A report on the default (ci) preset, with
# what accuracy costs (a short accuracy sweep) and the engines' speed (a short bench) in it.
main: install install-liggghts install-report-tools
	$(MAKE) accuracy-quick bench-quick verify
	$(MAKE) -j2 report PRESET=$(PRESET) BENCH=reports/build/bench-quick.csv \
	  ACCURACY=reports/build/accuracy-quick/accuracy.csv

demo: install install-liggghts
	$(GRANVAL) plan scenes/bounce.toml
	$(RUN_LAUNCHER) $(GRANVAL) run scenes/bounce.toml --engine numba --out $(RUNS)/bounce.numba.h5
	$(RUN_LAUNCHER) $(GRANVAL) run scenes/bounce.toml --engine liggghts --out $(RUNS)/bounce.liggghts.h5

# two pytest workers (pytest-xdist), each test file whole on one of them: CI has two cores
TEST_WORKERS ?= 2

test: install install-liggghts install-report-tools
	$(VENV_PYTHON) -m pytest -q -n $(TEST_WORKERS) --dist loadgroup

# the fast tier: every test but those marked slow (the pipelines through make and the long runs: tests/conftest.py)
test-fast: install install-liggghts install-report-tools
	$(VENV_PYTHON) -m pytest -q -n $(TEST_WORKERS) --dist loadgroup -m "not slow"

clean:
	rm -rf $(RUNS) reports/build

# --- granval bench and the accuracy-vs-cost study (studies/bench.py, studies/accuracy.py) ---------------------
# Two threads for the bench (it measures 1 and 2 itself); the sweep runs one thread per run.
.PHONY: bench bench-quick accuracy accuracy-quick
bench:
	NUMBA_NUM_THREADS=2 $(GRANVAL) bench --out reports/build/bench.csv
bench-quick:
	NUMBA_NUM_THREADS=2 $(GRANVAL) bench --quick --out reports/build/bench-quick.csv
accuracy:
	NUMBA_NUM_THREADS=1 $(GRANVAL) accuracy --out-dir reports/build
accuracy-quick:
	NUMBA_NUM_THREADS=1 $(GRANVAL) accuracy --quick --out-dir reports/build/accuracy-quick

# --- Appendix A: friction-model comparison runs, parameter sweeps, statistics, figures, report ----------------
# Every run, statistic and figure is a file target: make redoes a target only when its scene, its engine's code
# (solver/ for numba runs and for the settled beds, liggghts_inputs/ for LIGGGHTS runs, lammps_inputs/ for LAMMPS
# runs, granval/external.py for both) or comparison/ changed, and an interrupted `make` resumes (trajectories are
# renamed into place when complete; runs also resume from their checkpoints). The preset is part of every path: runs/<preset>/... `make -j2` runs two at a time.
#   make appendix-a [PRESET=ci|flow]   runs, statistics, figures, agreement.csv, claims.csv (ci: minutes on 2 cores)
#   make report [PRESET=...]           reports/build/appendix-a-<preset>.html and .pdf
#   make publish PRESET=flow           the channel-flow report into reports/published/ (hours: resumable)
#   make paper                         the same at the paper's size (days: not for a laptop)
# EXPERIMENT=digitized.csv adds Natarajan et al. (1995) points to the figures (columns: comparison/figures.py).
PRESET ?= ci
EXPERIMENT ?=
BENCH ?= $(wildcard reports/build/bench.csv)
ACCURACY ?= $(wildcard reports/build/accuracy.csv)
SCENES ?= scenes
R := $(RUNS)/$(PRESET)
BUILD ?= reports/build
REPORT := $(BUILD)/appendix-a-$(PRESET)
PIPELINE := $(GRANVAL)
# numba's default TBB threading layer can spin forever in its exit handler once a run is done (seen here with
# Debian's libtbb 2021): the OpenMP layer exits cleanly, and make needs its commands to exit
export NUMBA_THREADING_LAYER ?= omp
# parallelism comes from make -j (independent runs), not threads: one thread per run keeps two runs on two cores
# from spinning at each other's parallel barriers
export NUMBA_NUM_THREADS ?= 1

# A run's code: its engine's folder (and the protocol that settles every bed), the scene as data and the ground
# floor's physics both engines step with (dt, masses, dampings, effects: solver/specialise.py's GROUND_PHYSICS);
# tests/test_architecture_floors.py holds these lists to the modules the bed key hashes
SCENE_CODE := granval/scene.py granval/generators.py granval/overrides.py granval/physics.py granval/effects.py
SOLVER_CODE := $(wildcard solver/*.py protocol/*.py) $(SCENE_CODE) granval/rows.py
LIGGGHTS_CODE := $(wildcard liggghts_inputs/*.py liggghts_inputs/*.in) $(SCENE_CODE) granval/external.py
LAMMPS_CODE := $(wildcard lammps_inputs/*.py lammps_inputs/*.in) $(SCENE_CODE) granval/external.py
STATS_CODE := $(wildcard comparison/*.py)
REPORT_CODE := $(wildcard reports/*.py)

# The run matrix, granval/matrix.toml (cases, models, replicas, sweeps, the studies), is the one list of runs:
# granval/matrix.py writes this preset's rules from it into $(R)/matrix.mk, included here: one rule per bed (each
# case and replica its own bed, settled from another [sample] seed: granval settle --replica K) and per run
# (<case>.r<K>.<tag>.h5 from its replica's bed, on its scene, its engine's code and the bed), each command prefixed
# by $(RUN_LAUNCHER); the profile and sweep figures; the lists the rules below read (MATRIX_STATS, MATRIX_FIGURES,
# MATRIX_CASES, ANGLE_STATS, CURTAIN_STATS, KN_STATS, SOFT_*). Adding a case or a model is an edit of that file
# alone. REPLICAS="1 2" and CURTAIN_TAG=<tag> replace the file's replicas and curtain run.
MATRIX_FILE ?= granval/matrix.toml
REPLICAS ?=
CURTAIN_TAG ?=
MATRIX_ARGS := $(strip --preset $(PRESET) $(if $(REPLICAS),--replicas $(REPLICAS)) \
  $(if $(CURTAIN_TAG),--curtain-tag $(CURTAIN_TAG)) --matrix $(MATRIX_FILE))
MATRIX_MK := $(R)/matrix.mk
# the pipeline's steps (the report's cases, labels and pairs) read the same file
export GRANVAL_MATRIX := $(abspath $(MATRIX_FILE))
# LIGGGHTS runs on LIGGGHTS_NP MPI ranks (started by $$GRANVAL_MPI_LAUNCHER, default mpirun; srun in an allocation)
LIGGGHTS_NP ?= 1
LIGGGHTS_RANKS = $(if $(filter-out 1,$(LIGGGHTS_NP)),--np $(LIGGGHTS_NP))
# LAMMPS runs on LAMMPS_NP MPI ranks (the same launcher template; by default the mpich wheel's mpiexec)
LAMMPS_NP ?= 1
LAMMPS_RANKS = $(if $(filter-out 1,$(LAMMPS_NP)),--np $(LAMMPS_NP))
# make remakes an included makefile before anything else (with -n too), then starts again: here when the matrix
# file or its reader changed, or the arguments it was written with differ. Writing it needs granval: a fresh clone
# installs first (even for make -n), an installed one is not installed again (not even by make -B). The goals that
# run nothing read none.
NO_MATRIX_GOALS := clean install venv install-liggghts install-report-tools
ifneq ($(filter-out $(NO_MATRIX_GOALS),$(or $(MAKECMDGOALS),install)),)
include $(MATRIX_MK)
endif
ifneq ($(strip $(MATRIX_MADE_WITH)),$(MATRIX_ARGS))
$(MATRIX_MK): matrix-args-changed
endif
# (its inputs named by absolute path: other targets than the code files, whose order-only wait for the install
# make -B would otherwise redo before every dry run)
$(MATRIX_MK): $(abspath $(MATRIX_FILE) granval/matrix.py) | $(if $(READY),$(filter-out $(wildcard $(INSTALLED)),$(INSTALLED)))
	$(GRANVAL) matrix make $(MATRIX_ARGS) --out $@
.PHONY: matrix-args-changed

CASES := $(MATRIX_CASES)
ALL_STATS := $(MATRIX_STATS)
FIGURES := $(MATRIX_FIGURES) $(foreach c,$(CASES),$(R)/figures/verdicts-$(c).png)
# pictures of each case's scene (granval snapshot): the last frame of its Numba static run, and a strip of frames
SCENE_PICTURES := $(foreach c,$(CASES),$(R)/figures/scene-$(c).png $(R)/figures/frames-$(c).png)
FIGURES += $(SCENE_PICTURES)
EXP := $(if $(EXPERIMENT),--experiment $(EXPERIMENT))

# the statistics a run gives (profile, flow rate, the six quantities with their errors, run facts)
$(R)/%.stats.json: $(R)/%.h5 $(STATS_CODE)
	$(GRANVAL) stats $< --preset $(PRESET) --json $@

$(R)/figures/scene-%.png: $(R)/%.r1.numba-static.h5 reports/snapshot.py
	$(GRANVAL) snapshot $< --out $@
$(R)/figures/frames-%.png: $(R)/%.r1.numba-static.h5 reports/snapshot.py
	$(GRANVAL) snapshot $< --strip 6 --out $@
# (the profile and sweep figures' rules, fig13-, fig14-, fig12-: the matrix's)
$(R)/figures/verdicts-%.png: $(R)/agreement.csv $(STATS_CODE) $(REPORT_CODE)
	$(PIPELINE) figure verdicts $< --case $* --title "$*: differences against their margins" --out $@
$(R)/agreement.csv: $(ALL_STATS) $(STATS_CODE) $(REPORT_CODE)
	$(PIPELINE) agreement $(ALL_STATS) --out $@
# Appendix A's statements C1-C6 judged by their rules (docs/appendix-a-verdicts.md); C6's cost from the bench
$(R)/claims.csv: $(ALL_STATS) $(R)/agreement.csv $(STATS_CODE) $(REPORT_CODE) $(BENCH)
	$(PIPELINE) claims $(ALL_STATS) --agreement $(R)/agreement.csv $(if $(BENCH),--bench $(BENCH)) --out $@

# optional parts, shown when made: make bench, make accuracy, make rose-tanaka
FIG2 ?= $(wildcard $(R)/figures/fig2-rose-tanaka.png)
# the regime check's H_c (make hopper-drain PRESET=<preset>: the channel's hopper drained), read beside the runs
APPENDIX_DRAIN := $(wildcard $(R)/hopper_drain.numba.drain.json $(R)/hopper_drain-rough.numba.drain.json)
# and the price of its k_n, N and integrator where make softening has measured it (runs/<preset>/softening-errors.csv)
APPENDIX_SOFTENING := $(wildcard $(R)/softening-errors.csv)
$(REPORT).html: $(ALL_STATS) $(FIGURES) $(R)/agreement.csv $(R)/claims.csv $(REPORT_CODE) $(BENCH) $(ACCURACY) $(FIG2) \
  $(APPENDIX_DRAIN) $(APPENDIX_SOFTENING)
	$(PIPELINE) report --preset $(PRESET) --stats $(ALL_STATS) --figures $(FIGURES) $(FIG2) \
	  --agreement $(R)/agreement.csv --claims $(R)/claims.csv $(if $(BENCH),--bench $(BENCH)) $(if $(ACCURACY),--accuracy $(ACCURACY)) \
	  $(if $(VERIFY),--verification $(VERIFY)) $(if $(APPENDIX_SOFTENING),--softening $(APPENDIX_SOFTENING)) $(EXP) --out $@
$(REPORT).pdf: $(REPORT).html
	$(PIPELINE) pdf $< --out $@

.PHONY: appendix-a report paper paper-plan publish install-report-tools
appendix-a: $(FIGURES) $(R)/agreement.csv $(R)/claims.csv
	@$(PIPELINE) verdicts $(R)/agreement.csv
report: $(REPORT).html $(REPORT).pdf
# the paper's size takes hours to days: its cost is printed first (granval plan: particle-steps, and the time on this
# machine from the bench's rates, reports/build/bench.csv when made), for one bed and one run of each case
paper: paper-plan
	$(MAKE) report PRESET=paper
paper-plan:
	@for case in channel_smooth channel_rough; do for engine in numba liggghts lammps; do \
	  ranks=$(LIGGGHTS_NP); [ $$engine = lammps ] && ranks=$(LAMMPS_NP); \
	  $(GRANVAL) plan $(SCENES)/$$case.toml --preset paper --engine $$engine --ranks $$ranks --cost-only \
	    $(if $(BENCH),--bench $(BENCH)) || exit 2; done; done
	@echo "make paper settles $(words $(CASES)) x $(words $(MATRIX_REPLICAS)) beds and runs $(words $(filter numba%,$(MATRIX_TAGS))) Numba, \
	$(words $(filter liggghts%,$(MATRIX_TAGS))) LIGGGHTS and $(words $(filter lammps%,$(MATRIX_TAGS))) LAMMPS tags x $(words $(MATRIX_REPLICAS)) replicas of each case and $(words $(SWEEP_TAGS)) \
	Numba sweep tags x $(words $(MATRIX_REPLICAS)) replicas: about that many times the costs above"
# the published channel-flow report: built like `make report`, then copied with its agreement table
PUBLISHED := reports/published
# a published report has its regime check's H_c: the drains first (the smooth hopper's, and the rough one's where
# the preset has a <preset>-rough drain), then the report that reads them
ROUGH_DRAIN := $(if $(shell grep -q '^\[presets\.$(PRESET)-rough\]' $(SCENES)/hopper_drain.toml && echo y),\
  $(R)/hopper_drain-rough.numba.drain.png)
publish: $(R)/hopper_drain.numba.drain.png $(ROUGH_DRAIN)
	$(MAKE) $(REPORT).html $(REPORT).pdf PRESET=$(PRESET)
	@mkdir -p $(PUBLISHED)
	cp $(REPORT).html $(PUBLISHED)/appendix-a-$(PRESET).html
	cp $(REPORT).pdf $(PUBLISHED)/appendix-a-$(PRESET).pdf
	cp $(R)/agreement.csv $(PUBLISHED)/agreement-$(PRESET).csv
	cp $(R)/claims.csv $(PUBLISHED)/claims-$(PRESET).csv
	for f in json csv png; do cp $(R)/hopper_drain.numba.drain.$$f $(PUBLISHED)/hopper-drain-$(PRESET).$$f; done
	$(if $(ROUGH_DRAIN),for f in json csv png; do cp $(R)/hopper_drain-rough.numba.drain.$$f \
	  $(PUBLISHED)/hopper-drain-rough-$(PRESET).$$f; done)

# the PDF is the HTML printed by headless Chromium; pdftoppm (poppler) is what the report tests look with
install-report-tools: $(REPORT_TOOLS)
$(REPORT_TOOLS) &:
	apt-get update -qq && apt-get install -y -qq --no-install-recommends chromium poppler-utils

# --- Section 3.2: the draining hopper (no recycling): mass flow rate against bed height, critical height ---------
#   make hopper-drain [PRESET=quick]   runs/<preset>/hopper_drain.numba.h5, its .drain.csv and .drain.png
.PHONY: hopper-drain
hopper-drain: $(R)/hopper_drain.numba.drain.png
$(R)/hopper_drain.numba.h5: $(SCENES)/hopper_drain.toml $(SOLVER_CODE)
	$(RUN_LAUNCHER) $(GRANVAL) run $< --preset $(PRESET) --engine numba --out $@ --quiet
$(R)/hopper_drain.numba.drain.png: $(R)/hopper_drain.numba.h5 $(STATS_CODE)
	$(GRANVAL) drain $< --out-dir $(R)
#   make hopper-drain-rough [PRESET=flow]   the rough channel's hopper (its angle and walls: the <preset>-rough
#                                           preset): the rough cases' H_c
.PHONY: hopper-drain-rough
hopper-drain-rough: $(R)/hopper_drain-rough.numba.drain.png
$(R)/hopper_drain-rough.numba.h5: $(SCENES)/hopper_drain.toml $(SOLVER_CODE)
	$(RUN_LAUNCHER) $(GRANVAL) run $< --preset $(PRESET)-rough --engine numba --out $@ --quiet
$(R)/hopper_drain-rough.numba.drain.png: $(R)/hopper_drain-rough.numba.h5 $(STATS_CODE)
	$(GRANVAL) drain $< --out-dir $(R)
# the curtain's hopper (scenes/curtain_drain.toml, the slab preset's geometry): make curtain-drain PRESET=slab
.PHONY: curtain-drain
curtain-drain: $(R)/curtain_drain.numba.drain.png
$(R)/curtain_drain.numba.h5: $(SCENES)/curtain_drain.toml $(SOLVER_CODE)
	$(RUN_LAUNCHER) $(GRANVAL) run $< --preset $(PRESET) --engine numba --out $@ --quiet
$(R)/curtain_drain.numba.drain.png: $(R)/curtain_drain.numba.h5 $(STATS_CODE)
	$(GRANVAL) drain $< --window 0.05 --t-start 0.1 --out-dir $(R)
#   make hopper-drain-a60 [PRESET=quick]   the same at Fig. 10's alpha = 60 deg: the critical height that Fig. 10's
#                                          channel bed (the tall preset, docs/soft-particles.md) must stand above
.PHONY: hopper-drain-a60
hopper-drain-a60: $(R)/hopper_drain-a60.numba.drain.png
$(R)/hopper_drain-a60.numba.h5: $(SCENES)/hopper_drain.toml $(SOLVER_CODE)
	$(RUN_LAUNCHER) $(GRANVAL) run $< --preset $(PRESET) --angle 60 --engine numba --out $@ --quiet
$(R)/hopper_drain-a60.numba.drain.png: $(R)/hopper_drain-a60.numba.h5 $(STATS_CODE)
	$(GRANVAL) drain $< --out-dir $(R)

# --- Section 3.2, Fig. 2: mass flow rate against the hopper angle, Eq. 19 (Rose & Tanaka 1959) ----------------
#   make rose-tanaka [PRESET=ci]   the smooth channel at four angles (each its own bed), Eq. 19 fitted to the two
#                                  largest (the paper's A = 0.149 kg/s at its size and stiffness)
# (the angles and the model: [rose_tanaka] of granval/matrix.toml, its runs' statistics ANGLE_STATS)
.PHONY: rose-tanaka
rose-tanaka: $(R)/figures/fig2-rose-tanaka.png
$(R)/figures/fig2-rose-tanaka.png: $(ANGLE_STATS) $(STATS_CODE) $(REPORT_CODE)
	@mkdir -p $(@D)
	$(PIPELINE) figure rose-tanaka $(ANGLE_STATS) --title "Smooth channel: m-dot against alpha (Fig. 2, Eq. 19)" --out $@

# --- Section 4: the particle curtain (Figs. 6-11): runs, their statistics, figures and report -----------------
#   make curtain [PRESET=ci|quick]   reports/build/curtain-<preset>.html and .pdf from runs/<preset>/curtain.r1.*,
#                                    the k_n study (Fig. 9) and the soft-particle channel (Figs. 10-11)
#   make kn-study, make soft         the Fig. 9 runs and figure, the Fig. 10 runs, table and figure alone
# Incremental like Appendix A: the beds, the runs, their statistics JSON (comparison/curtain.py, soft.py), the
# figures and the report are file targets redone only when their scene, code or inputs change.
# The runs: [curtain], [kn_study] (Fig. 9: the curtain at a periodic depth of 3 D at several k_n, all from its own
# bed) and [soft] (Figs. 10-11: the smooth channel at alpha = 60 deg, resolved references and N = 15 runs at
# decreasing k_n, both friction models, each preset's own; quick's live in runs/tall/ on the tall bed, above the
# critical height) of granval/matrix.toml, their
# statistics CURTAIN_STATS, KN_STATS, SOFT_REFERENCE_EXIT and SOFT_EXITS (in SOFT_R, the runs' folder).
CURTAIN_REPORT := $(BUILD)/curtain-$(PRESET)
SOFT_TABLE := $(R)/soft-errors.csv

# a preset without a k_n study or a soft-particle sweep (none defined for it) leaves their figures out
CURTAIN_FIGURES := $(foreach k,fig6 fig7 fig8 width $(if $(KN_STATS),fig9) $(if $(SOFT_REFERENCE_EXIT),fig10 fig11),\
  $(R)/figures/curtain-$(k).png)
# the scene pictures of the curtain run (granval snapshot, rules from the matrix): side and top view, a strip
CURTAIN_FIGURES += $(CURTAIN_PICTURES)
SOFT_INPUTS := $(if $(SOFT_REFERENCE_EXIT),$(SOFT_TABLE))
# where they exist, the critical height of Fig. 10's hopper (make hopper-drain-a60: granval drain's RUN.drain.json)
# beside the ladder's bed, and the softening study's resolved-n.csv (make softening PRESET=$(SOFTENING_PRESET));
# without them the report says "not measured"
SOFTENING_PRESET ?= flow
SOFT_DRAIN := $(wildcard $(R)/hopper_drain-a60.numba.drain.json)
# and the critical height of the curtain's own hopper (make curtain-drain: scenes/curtain_drain.toml) beside its bed
CURTAIN_DRAIN := $(wildcard $(R)/curtain_drain.numba.drain.json)
CURTAIN_RESOLVED := $(wildcard $(RUNS)/$(SOFTENING_PRESET)/resolved-n.csv)
$(R)/%.curtain.json: $(R)/%.h5 $(STATS_CODE)
	$(PIPELINE) curtain-stats $< --out $@
$(SOFT_R)/%.exit.json: $(SOFT_R)/%.h5 $(STATS_CODE)
	$(PIPELINE) soft-stats $< --out $@
ifneq ($(SOFT_REFERENCE_EXIT),)
$(SOFT_TABLE): $(SOFT_REFERENCE_EXIT) $(SOFT_EXITS) $(STATS_CODE) $(REPORT_CODE)
	$(PIPELINE) soft-errors --reference $< $(SOFT_EXITS) --out $@
endif
$(R)/figures/curtain-fig6.png $(R)/figures/curtain-fig7.png $(R)/figures/curtain-fig8.png \
$(R)/figures/curtain-width.png: $(R)/figures/curtain-%.png: $(CURTAIN_STATS) $(STATS_CODE) $(REPORT_CODE)
	$(PIPELINE) curtain-figure $* $< --out $@
$(R)/figures/curtain-fig9.png: $(KN_STATS) $(STATS_CODE) $(REPORT_CODE)
	$(PIPELINE) section43-figure fig9 $(KN_STATS) --out $@
$(R)/figures/curtain-fig10.png: $(SOFT_TABLE) $(STATS_CODE) $(REPORT_CODE)
	$(PIPELINE) section43-figure fig10 $< --out $@
$(R)/figures/curtain-fig11.png: $(CURTAIN_STATS) $(SOFT_TABLE) $(STATS_CODE) $(REPORT_CODE)
	$(PIPELINE) section43-figure fig11 $(CURTAIN_STATS) $(SOFT_TABLE) --out $@
$(CURTAIN_REPORT).html: $(CURTAIN_STATS) $(KN_STATS) $(SOFT_INPUTS) $(SOFT_DRAIN) $(CURTAIN_DRAIN) $(CURTAIN_RESOLVED) \
  $(CURTAIN_FIGURES) $(REPORT_CODE)
	$(PIPELINE) curtain-report --preset $(PRESET) --stats $< $(if $(KN_STATS),--kn $(KN_STATS)) \
	  $(if $(SOFT_INPUTS),--soft $(SOFT_INPUTS)) $(if $(SOFT_DRAIN),--drain $(SOFT_DRAIN)) \
	  $(if $(CURTAIN_RESOLVED),--resolved $(CURTAIN_RESOLVED)) $(if $(CURTAIN_DRAIN),--curtain-drain $(CURTAIN_DRAIN)) \
	  --figures $(CURTAIN_FIGURES) --out $@
$(CURTAIN_REPORT).pdf: $(CURTAIN_REPORT).html
	$(PIPELINE) pdf $< --out $@
.PHONY: curtain kn-study soft publish-curtain
curtain: $(CURTAIN_REPORT).html $(CURTAIN_REPORT).pdf
# the published Section 4 report (make publish-curtain PRESET=quick; its Fig. 10 ladder alone is 28 runs on the tall bed)
publish-curtain: $(CURTAIN_REPORT).html $(CURTAIN_REPORT).pdf
	@mkdir -p $(PUBLISHED)
	cp $(CURTAIN_REPORT).html $(PUBLISHED)/curtain-$(PRESET).html
	cp $(CURTAIN_REPORT).pdf $(PUBLISHED)/curtain-$(PRESET).pdf
kn-study: $(R)/figures/curtain-fig9.png
soft: $(R)/figures/curtain-fig10.png

# --- the price of every softened preset ([softening] of granval/matrix.toml) ----------------------------------
#   make softening PRESET=flow   the Appendix A scenes at each published preset's (k_n, N) and at k_n = 1e5 N/m,
#                                N = 50, both friction models: runs/flow/softening-errors.csv (the six quantities'
#                                errors, 90 % intervals from the replicas), cheapest-within-5.csv (granval plan
#                                --accuracy reads it), figures/accuracy-cost-<scene>.png, resolved-n.csv (the N at
#                                which each model's error falls below the Appendix A margins: those of the preset's
#                                agreement.csv where make appendix-a has written it, else the fallback, labelled);
#                                publish-softening copies them
SOFTENING_RESOLVED := $(if $(SOFTENING_TABLE),$(dir $(SOFTENING_TABLE))resolved-n.csv)
SOFTENING_AGREEMENT := $(if $(SOFTENING_TABLE),$(wildcard $(dir $(SOFTENING_TABLE))agreement.csv))
ifneq ($(SOFTENING_RESOLVED),)
$(SOFTENING_RESOLVED): $(SOFTENING_TABLE) $(SOFTENING_AGREEMENT) $(STATS_CODE) $(REPORT_CODE)
	$(PIPELINE) resolved-n $< $(if $(SOFTENING_AGREEMENT),--agreement $(SOFTENING_AGREEMENT)) --out $@
endif
.PHONY: softening publish-softening
softening: $(SOFTENING_TABLE) $(SOFTENING_CHEAPEST) $(SOFTENING_FIGURES) $(SOFTENING_RESOLVED)
publish-softening: softening
	@mkdir -p $(PUBLISHED)
	cp $(SOFTENING_TABLE) $(PUBLISHED)/softening-errors-$(PRESET).csv
	cp $(SOFTENING_CHEAPEST) $(PUBLISHED)/cheapest-within-5-$(PRESET).csv
	cp $(SOFTENING_RESOLVED) $(PUBLISHED)/resolved-n-$(PRESET).csv

# --- granval verify: Chung & Ooi impact tests 1-6 against the closed forms, every engine ---------------------
# (docs/verification-benchmarks.md), and the grazing wall-impact sweep in every engine (grazing.csv, grazing.png:
# an engine that gains energy is named); the report shows them in its Verification section when made.
.PHONY: verify
VERIFY ?= $(if $(wildcard reports/build/verify/oblique.csv),reports/build/verify)
verify:
	$(GRANVAL) verify --out-dir reports/build/verify

# --- every rule that runs granval installs first ------------------------------------------------------------------
# Each such rule depends on the code it runs (a scene, solver/, liggghts_inputs/, comparison/, reports/), and that
# code waits for the install and the engines (order-only: installing again redoes nothing), the report's code for
# the PDF printer too; so `make -j2 report` in a fresh clone installs before its first run. The targets that run
# granval on no file of their own wait for it directly.
$(wildcard $(SCENES)/*.toml scenes/*.toml granval/*.py solver/*.py protocol/*.py liggghts_inputs/*.py \
  liggghts_inputs/*.in comparison/*.py studies/*.py cli/*.py): | $(READY)
$(wildcard reports/*.py): | $(READY) $(if $(READY),$(REPORT_TOOLS))
bench bench-quick accuracy accuracy-quick verify paper-plan: | $(READY)
