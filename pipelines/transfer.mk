# The whole chain, from a folder of motion files and a pairs file to BVH, GIF and HTML outputs, one rule per artifact:
#   convert -> features/NAME.npy (+ .txt caption, .json provenance)
#   invert  -> noise/NAME.h5 (and the noise cache the transfers read)
#   transfer -> transfers/LEADER__FOLLOWER.npy (+ .json sidecar)
#   export  -> .bvh (feet locked as the sidecar says), render -> .gif (leader | follower | output), view -> .html
#
#   make -f pipelines/transfer.mk SRC=examples/cmu PAIRS=pipelines/example_pairs.txt OUT=build/transfers -j2
#
# SRC holds NAME.bvh, NAME.bvh.gz or NAME.npz files with their NAME.txt captions; each line of PAIRS is
# "LEADER FOLLOWER" (names without suffix; # starts a comment). MODEL_FLAGS picks the model (default: the bundled one),
# e.g. MODEL_FLAGS="--model DIR --device cpu"; TRANSFER_FLAGS adds transfer options, e.g. "--direction copy".
# Every process writes only its own target (and its sidecars), so -j is safe; touching one input redoes only what
# depends on it, and a second make does nothing.
SRC ?= examples/cmu
PAIRS ?= pipelines/example_pairs.txt
OUT ?= build/transfers
MOMO ?= momo
MODEL_FLAGS ?=
TRANSFER_FLAGS ?=
CACHE ?= $(OUT)/cache

pairs := $(shell sed -e 's/\#.*//' $(PAIRS) | awk 'NF == 2 { print $$1 "__" $$2 }')
leader = $(word 1,$(subst __, ,$(1)))
follower = $(word 2,$(subst __, ,$(1)))
names := $(sort $(foreach pair,$(pairs),$(call leader,$(pair)) $(call follower,$(pair))))
outputs := $(foreach pair,$(pairs),$(addprefix $(OUT)/transfers/$(pair),.npy .bvh .gif .html))

.PHONY: all
all: $(names:%=$(OUT)/features/%.npy) $(names:%=$(OUT)/noise/%.h5) $(outputs)
.DELETE_ON_ERROR:

# convert (and transfer) skip work whose provenance matches; the touch then marks the target current for make too.
$(OUT)/features/%.npy: $(SRC)/%.bvh
	$(MOMO) convert $< -o $@ -q && touch $@
$(OUT)/features/%.npy: $(SRC)/%.bvh.gz
	$(MOMO) convert $< -o $@ -q && touch $@
$(OUT)/features/%.npy: $(SRC)/%.npz
	$(MOMO) convert $< -o $@ -q && touch $@

$(OUT)/noise/%.h5: $(OUT)/features/%.npy
	$(MOMO) invert $< -o $@ --no-check --cache $(CACHE) -q $(MODEL_FLAGS)

# The transfer reads the features (the leader's own path, its foot contacts) and finds their inversions in CACHE.
define pair_rules
$(OUT)/transfers/$(1).npy: $(OUT)/features/$(call leader,$(1)).npy $(OUT)/features/$(call follower,$(1)).npy \
                           $(OUT)/noise/$(call leader,$(1)).h5 $(OUT)/noise/$(call follower,$(1)).h5
	$(MOMO) transfer --leader $(OUT)/features/$(call leader,$(1)).npy \
	    --follower $(OUT)/features/$(call follower,$(1)).npy -o $$@ --cache $(CACHE) -q $(TRANSFER_FLAGS) $(MODEL_FLAGS) \
	    && touch $$@
$(OUT)/transfers/$(1).gif: $(OUT)/transfers/$(1).npy
	$(MOMO) render $(OUT)/features/$(call leader,$(1)).npy $(OUT)/features/$(call follower,$(1)).npy $$< -o $$@ \
	    --caption "leader: $$$$(cat $(OUT)/features/$(call leader,$(1)).txt)" \
	    --caption "follower: $$$$(cat $(OUT)/features/$(call follower,$(1)).txt)" --caption "output"
endef
$(foreach pair,$(pairs),$(eval $(call pair_rules,$(pair))))

$(OUT)/transfers/%.bvh: $(OUT)/transfers/%.npy
	$(MOMO) export $< -o $@ -q
$(OUT)/transfers/%.html: $(OUT)/transfers/%.npy
	$(MOMO) view $< -o $@
