// Compresses INPUT to OUTPUT with the default settings, as `hyperskin compress INPUT -o OUTPUT` does.
#include <hyperskin/hyperskin.h>

#include <cstdio>

int main(int argc, char** argv) {
    if (argc != 3) return std::fprintf(stderr, "usage: consumer INPUT OUTPUT\n"), 1;
    hyperskin::CompressSettings settings;  // 16 bones, 4 influences, quantized geometry
    hyperskin::CompressResult result;
    const hyperskin::Status status = hyperskin::compress(argv[1], argv[2], settings, &result);
    if (!status.ok) return std::fprintf(stderr, "Error: %s\n", status.message.c_str()), 2;
    std::printf("%s", hyperskin::reportText(result.report).c_str());
}
