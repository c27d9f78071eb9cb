// hyperskin: bounds-checked reads of glTF accessors. API and license in hyperskin.h.
// For models that no validation has seen whole (export reads accessors of the model it is still building);
// gltf/accessors.h's decodeAccessor reads validated ones.
#pragma once

#include <tiny_gltf.h>

#include <cstddef>
#include <string>
#include <vector>

namespace hyperskin {

// Points p at `size` bytes from `offset` into buffer view view_index; false when the view or its buffer does not
// exist or the bytes do not lie inside the view and the view inside its buffer.
bool viewBytes(const tinygltf::Model& model, int view_index, size_t offset, size_t size, const unsigned char*& p);

// Reads accessor `index` (dense part, then sparse substitution) as doubles: count x components values, element e
// at out[e * components ..]; with the normalized-integer rule (readComponent) unless as_stored (the integers as
// stored, which min/max hold). False, with error, where the accessor does not exist, its data or sparse data lie
// outside their buffer views, or a sparse index is >= count: "accessor 3: data lies outside its buffer view".
bool readAccessor(const tinygltf::Model& model, int index, std::vector<double>& out, int& components,
                  std::string& error, bool as_stored = false);

// Reads accessor `index`'s elements as stored: count x elementSize bytes, tightly packed, sparse values substituted.
// Errors as readAccessor.
bool readRawElements(const tinygltf::Model& model, int index, std::vector<unsigned char>& out, std::string& error);

}  // namespace hyperskin
