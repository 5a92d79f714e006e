#pragma once
// Composing layered avatars (DAMA §3.6): moving a layer from one avatar to another, stacking
// several garments of one kind, reordering and removing layers. Layers are anchored to body
// faces, so a layer moves between avatars of the same body topology (any shape and pose) by
// copying its anchored parameters; the stacking order is then enforced by restacking (each
// layer's offsets start on top of the largest offset of the layers below it on each face).
#include <filesystem>
#include <string>
#include <vector>

#include "dama/avatar/layered_avatar.h"
#include "dama/core/json.h"

namespace dama::compose {

// Throws dama::Error(source) unless both avatars anchor to the same body mesh: same model,
// model file, face count and subdivision level.
void require_same_topology(const avatar::LayeredAvatar& a, const avatar::LayeredAvatar& b,
                           const std::string& source);

// `base` if no layer has that name, else base_2, base_3, ...
std::string unique_layer_name(const avatar::LayeredAvatar& avatar, const std::string& base);

// Where a new layer of `label` goes by default (core/labels.h default_layer_order): above every
// layer of an equal or lower rank, so a second upper garment lands on top of the first.
int default_position(const avatar::LayeredAvatar& avatar, int label);

// Inserts `layer` at `position` (−1: default_position). The layer keeps its parameters; call
// avatar::restack afterwards. Returns its index.
int insert_layer(avatar::LayeredAvatar& avatar, avatar::Layer layer, int position = -1);

// Reorders the named layers: they take the slots they occupy now, in the order given (so
// "lower,upper" swaps two layers and leaves the others where they are; naming every layer gives
// the whole order). Unknown or repeated names throw dama::Error naming the current layers.
void reorder_layers(avatar::LayeredAvatar& avatar, const std::vector<std::string>& order);

// A deep copy of a layer's Gaussians (detached, cloned tensors).
model::AnchoredGaussians copy_gaussians(const model::AnchoredGaussians& g);

// Removes the named layer; unknown names and the last layer throw.
void remove_layer(avatar::LayeredAvatar& avatar, const std::string& name);

// "a,b,c" → {"a","b","c"} (empty fields dropped).
std::vector<std::string> split_names(const std::string& text);

// Writes the avatar directory (avatar.json, layers/, body.npz, export/posed and export/canonical
// splats, compose.json with `report`) under a temporary name, then renames it into place; an
// existing `out` is replaced only with `overwrite` and is never left half-written.
void write_composed_avatar(const std::filesystem::path& out, const avatar::LayeredAvatar& avatar,
                           const model::BodyRig& rig, const Json& report, bool overwrite);

}  // namespace dama::compose
