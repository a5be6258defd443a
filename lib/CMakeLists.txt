# Layers, lowest first. A library may only depend on those listed before it.
# pipeline, the top, holds the stages' runners (I/O, sharding, merging,
# bench modes); the layers below it keep the algorithms and their types.
set(BIPM_LAYERS core image geometry camera robotcar bev synth calib dataset infer pipeline
    CACHE INTERNAL "the libraries of lib/, lowest layer first")
foreach(layer ${BIPM_LAYERS})
  if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/${layer}/CMakeLists.txt)
    add_subdirectory(${layer})
  endif()
endforeach()
