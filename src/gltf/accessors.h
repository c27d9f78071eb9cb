// hyperskin: glTF accessor layout and decoding (component sizes, element layout, values, names for
// messages, byte range arithmetic). API and license in hyperskin.h.
#pragma once

#include <tiny_gltf.h>

#include <cstdint>
#include <string>
#include <vector>

namespace hyperskin {

// Bytes of one component of a glTF core component type (BYTE .. FLOAT): 1, 2 or 4; 0 for any other value
// (DOUBLE included: glTF 2.0 has no double accessors). Also declared in gltf/decompress.h.
int componentSize(int component_type);

// Components of one element of an accessor type: SCALAR 1, VEC2 2, VEC3 3, VEC4 4, MAT2 4, MAT3 9, MAT4 16;
// 0 for any other value.
int componentCount(int type);

// Bytes of one element in a tightly packed layout, as glTF lays it out: matrices of 1- and 2-byte components
// pad each column to 4 bytes (MAT2 of bytes: 8, MAT3 of bytes: 12, MAT3 of shorts: 24); otherwise
// componentSize * componentCount. 0 for an unknown type or component type.
uint64_t elementSize(int type, int component_type);
// elementSize(accessor.type, accessor.componentType).
uint64_t elementSize(const tinygltf::Accessor& accessor);

// Byte offset of component `c` (column-major, 0 .. componentCount - 1) inside an element, with the column
// padding of elementSize.
uint64_t componentOffset(int type, int component_type, int c);

// One component at p (little-endian, any alignment) as a double. normalized: glTF's normalized-integer rule,
// defined for BYTE (max(v / 127, -1)), UNSIGNED_BYTE (v / 255), SHORT (max(v / 32767, -1)) and
// UNSIGNED_SHORT (v / 65535); glTF 2.0 forbids normalized UNSIGNED_INT and FLOAT accessors, and `normalized`
// is ignored for them (the value as stored). An unknown component type reads as 0.
double readComponent(const unsigned char* p, int component_type, bool normalized);

// "SCALAR", "VEC3", ... ("unknown type" for any other value).
const char* typeName(int type);
// "unsigned byte", "float", ... ("unknown component type" for any other value).
const char* componentName(int component_type);
// An accessor's layout for messages: "VEC4 unsigned short normalized".
std::string describeAccessor(const tinygltf::Accessor& accessor);

// end = offset + (count - 1) * stride + element: one past the last byte that `count` elements of `element`
// bytes, `stride` apart, read from `offset`. count 0 gives end = offset. False when the sum overflows (or
// passes 2^62, far beyond any buffer).
bool byteRangeEnd(uint64_t offset, uint64_t count, uint64_t stride, uint64_t element, uint64_t& end);
// "begin..end" for messages.
std::string rangeText(uint64_t begin, uint64_t end);

// Reads the elements of an accessor that validation accepted (its byte ranges and sparse indices checked)
// into out: count * componentCount values, element i at out[i * components .. ]; applies the
// normalized-integer rule (unless raw: the integers as stored, which min/max hold) and sparse substitution.
// Values of an accessor without a buffer view start as zeros.
template <typename T>
void decodeAccessor(const tinygltf::Model& model, int index, std::vector<T>& out, bool raw = false);

// The values of a validated accessor without a buffer view, as far as they differ: its sparse values, then
// one element of zeros if some element is not substituted (glTF: the others are zeros). They have the
// accessor's bounds and finiteness, without decoding `count` elements (a 2 KB file can declare 2e8 of them).
template <typename T>
void decodeViewless(const tinygltf::Model& model, int index, std::vector<T>& out, bool raw = false);

extern template void decodeAccessor<float>(const tinygltf::Model&, int, std::vector<float>&, bool);
extern template void decodeAccessor<double>(const tinygltf::Model&, int, std::vector<double>&, bool);
extern template void decodeAccessor<uint32_t>(const tinygltf::Model&, int, std::vector<uint32_t>&, bool);
extern template void decodeViewless<double>(const tinygltf::Model&, int, std::vector<double>&, bool);

}  // namespace hyperskin
