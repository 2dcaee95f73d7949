# Default model v2: Bandai-Namco dataset-2 and the CMU clips of cmu-extra, both with their left/right mirrored copies,
# captioned (Bandai from the file names, CMU from its trial descriptions), clips drawn in proportion to their length
# (CMU has few long takes), crops of up to 196 frames; the x0 model starts from the bundled v1 weights (and keeps
# v1's normalisation statistics); the learning rate is constant, then falls along a half cosine over the last ANNEAL
# steps. Resumes where it stopped:
#   make -f pipelines/default_model_v2.mk WORK=/path/to/work [STEPS=7000] [ANNEAL=2000]
# A run folder under WORK does not outlive this machine; `make ... keep` copies the run's last saved EMA weights and
# its loss log into KEPT, which is committed. Where WORK holds no run but KEPT holds weights, the run goes on from them
# (a new optimiser, warmed up again, and a seed of its own, so no batch is drawn twice) for the steps left of STEPS.
# dataset-1 and ../shared/data/foreign/ stay held out: training reads neither; `judge` evaluates a snapshot on them:
#   make -f pipelines/default_model_v2.mk judge [JUDGE_MODEL=build/default-model-v2/run/model] [JUDGE_OUT=build/judge]
# (momo eval bandai, and momo eval foreign in momo transfer's default setting and unsmoothed, each then side by side
# with the bundled model's report in docs/ by momo eval compare).
SHARED ?= ../shared/data
WORK ?= build/default-model-v2
KEPT ?= runs/default-model-v2
STEPS ?= 7000
ANNEAL ?= 2000
INIT ?= momo_tools/assets/default_model
RUN = $(WORK)/run
JUDGE_MODEL ?= $(RUN)/model
JUDGE_OUT ?= build/judge
STEP_OF = python -c "import json, sys; print(json.load(open(sys.argv[1]))['training']['steps'])"

all: $(WORK)/features/.captioned
	if [ -f $(RUN)/state.pt ]; then done=$$(cat $(RUN)/base_step 2>/dev/null || echo 0); \
	elif [ -f $(KEPT)/model/weights.pt ]; then done=$$(cat $(KEPT)/step); init=$(KEPT)/model; \
	else done=0; init=$(INIT); fi; \
	left=$$(( $(STEPS) - done )); anneal=$$(( left < $(ANNEAL) ? left : $(ANNEAL) )); \
	if [ -f $(RUN)/state.pt ]; then \
	  momo train $(WORK)/features -o $(RUN) --resume --steps $$left --anneal $$anneal; \
	else \
	  mkdir -p $(RUN) && echo $$done > $(RUN)/base_step && \
	  momo train $(WORK)/features -o $(RUN) --config pipelines/default_model_v2.json --init $$init \
	    --steps $$left --anneal $$anneal --seed $$(( done + 1 )); \
	fi

# Copy the run's last saved weights into KEPT (run it between two saves, or with the run stopped), with KEPT/step the
# steps trained since v1 and KEPT/loss.csv the log of every stretch, its steps counted since v1.
keep:
	base=$$(cat $(RUN)/base_step 2>/dev/null || echo 0); step=$$($(STEP_OF) $(RUN)/model/model.json); \
	mkdir -p $(KEPT) && rm -rf $(KEPT)/model.new && cp -r $(RUN)/model $(KEPT)/model.new && \
	rm -rf $(KEPT)/model && mv $(KEPT)/model.new $(KEPT)/model && \
	{ [ -f $(KEPT)/loss.csv ] && awk -F, -v base=$$base 'NR == 1 || $$1 <= base' $(KEPT)/loss.csv \
	  || echo "step,loss,lr,seconds"; } > $(KEPT)/loss.new && \
	awk -F, -v OFS=, -v base=$$base -v step=$$step 'NR > 1 && $$1 <= step { $$1 += base; print }' $(RUN)/loss.csv \
	  >> $(KEPT)/loss.new && mv $(KEPT)/loss.new $(KEPT)/loss.csv && echo $$(( base + step )) > $(KEPT)/step

judge:
	momo eval bandai --dataset $(SHARED)/bandai-namco/dataset-1 -o $(JUDGE_OUT)/bandai --model $(JUDGE_MODEL)
	momo eval foreign --foreign $(SHARED)/foreign --examples examples --bandai $(SHARED)/bandai-namco/dataset-1 \
	  -o $(JUDGE_OUT)/foreign --no-rotations --setting path+plant --setting path+plant+smooth --model $(JUDGE_MODEL)
	momo eval compare docs/reports/bandai.json $(JUDGE_OUT)/bandai --label v1 --label candidate
	momo eval compare docs/reports/foreign.json $(JUDGE_OUT)/foreign --label v1 --label candidate

$(WORK)/bandai/.unpacked: $(SHARED)/bandai-namco/dataset-2.tar.xz
	mkdir -p $(WORK)/bandai && tar -xJf $< -C $(WORK)/bandai && touch $@

$(WORK)/cmu/.unpacked: $(SHARED)/cmu-extra/cmu-extra.tar.xz
	mkdir -p $(WORK)/cmu && tar -xJf $< -C $(WORK)/cmu && touch $@

$(WORK)/features/.captioned: $(WORK)/bandai/.unpacked $(WORK)/cmu/.unpacked
	momo convert $(WORK)/bandai/data $(WORK)/cmu -o $(WORK)/features --jobs 2 --mirror
	python -m momo_tools.train.bandai_captions $(WORK)/features
	python -m momo_tools.train.cmu_captions $(WORK)/features $(SHARED)/cmu-extra/MANIFEST.tsv && touch $@

.PHONY: all keep judge
