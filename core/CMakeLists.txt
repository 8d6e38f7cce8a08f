# core/: one static library per folder, each linking only the folders below it
# (docs/architecture.md draws the graph). A header included from a folder that is not a
# declared dependency fails to link, so a cycle cannot hide. No gRPC, protobuf or
# prometheus-cpp anywhere here: no target below links them.
#
#   base ── simd
#    └── geometry ── codec
#         ├── skinning (simd) ── io
#         ├── preprocess
#         ├── quality
#         └── render
#   model (preprocess, skinning, simd) ── retarget ── eval (io, quality)
add_subdirectory(base)
add_subdirectory(simd)
add_subdirectory(geometry)
add_subdirectory(codec)
add_subdirectory(skinning)
add_subdirectory(preprocess)
add_subdirectory(io)
add_subdirectory(quality)
add_subdirectory(render)
add_subdirectory(model)
add_subdirectory(retarget)
add_subdirectory(eval)
