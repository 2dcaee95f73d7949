# Default model v2: Bandai-Namco dataset-2 and the CMU clips of cmu-extra, both with their left/right mirrored copies,
# captioned (Bandai from the file names, CMU from its trial descriptions), clips drawn in proportion to their length
# (CMU has few long takes), crops of up to 196 frames; the x0 model starts from the bundled v1 weights (and keeps
# v1's normalisation statistics); the learning rate is constant, then falls along a half cosine over the last ANNEAL
# steps. Resumes where it stopped:
#   make -f pipelines/default_model_v2.mk WORK=/path/to/work [STEPS=7000] [ANNEAL=2000]
# dataset-1 and ../shared/data/foreign/ stay held out: nothing here reads them.
SHARED ?= ../shared/data
WORK ?= build/default-model-v2
STEPS ?= 7000
ANNEAL ?= 2000
INIT ?= momo_tools/assets/default_model

all: $(WORK)/features/.captioned
	if [ -f $(WORK)/run/state.pt ]; then \
	  momo train $(WORK)/features -o $(WORK)/run --resume --steps $(STEPS) --anneal $(ANNEAL); \
	else \
	  momo train $(WORK)/features -o $(WORK)/run --config pipelines/default_model_v2.json --init $(INIT) \
	    --steps $(STEPS) --anneal $(ANNEAL); \
	fi

$(WORK)/bandai/.unpacked: $(SHARED)/bandai-namco/dataset-2.tar.xz
	mkdir -p $(WORK)/bandai && tar -xJf $< -C $(WORK)/bandai && touch $@

$(WORK)/cmu/.unpacked: $(SHARED)/cmu-extra/cmu-extra.tar.xz
	mkdir -p $(WORK)/cmu && tar -xJf $< -C $(WORK)/cmu && touch $@

$(WORK)/features/.captioned: $(WORK)/bandai/.unpacked $(WORK)/cmu/.unpacked
	momo convert $(WORK)/bandai/data $(WORK)/cmu -o $(WORK)/features --jobs 2 --mirror
	python -m momo_tools.train.bandai_captions $(WORK)/features
	python -m momo_tools.train.cmu_captions $(WORK)/features $(SHARED)/cmu-extra/MANIFEST.tsv && touch $@

.PHONY: all
