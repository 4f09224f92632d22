# proto/: the wire contract (package reacq.v1) as its own library, `reacq_proto`: the messages
# and the gRPC stubs, generated with protoc + grpc_cpp_plugin. Also the standard
# grpc.health.v1 messages, so that server reflection can describe the health service and
# clients have a stub. Include as "reacq/v1/reacq.grpc.pb.h" and "grpc/health/v1/health.grpc.pb.h".
find_package(Protobuf REQUIRED)
find_package(gRPC CONFIG REQUIRED)

set(REACQ_PROTO_FILES reacq/v1/reacq.proto grpc/health/v1/health.proto)
set(REACQ_PROTO_OUT ${CMAKE_CURRENT_BINARY_DIR})
set(generated_sources)
foreach(proto ${REACQ_PROTO_FILES})
  get_filename_component(dir ${proto} DIRECTORY)
  get_filename_component(stem ${proto} NAME_WE)
  set(out ${REACQ_PROTO_OUT}/${dir}/${stem})
  add_custom_command(
    OUTPUT ${out}.pb.cc ${out}.pb.h ${out}.grpc.pb.cc ${out}.grpc.pb.h
    COMMAND ${CMAKE_COMMAND} -E make_directory ${REACQ_PROTO_OUT}
    COMMAND protobuf::protoc
      --proto_path=${CMAKE_CURRENT_SOURCE_DIR}
      --cpp_out=${REACQ_PROTO_OUT}
      --grpc_out=${REACQ_PROTO_OUT}
      --plugin=protoc-gen-grpc=$<TARGET_FILE:gRPC::grpc_cpp_plugin>
      ${proto}
    DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/${proto} protobuf::protoc gRPC::grpc_cpp_plugin
    WORKING_DIRECTORY ${CMAKE_CURRENT_SOURCE_DIR}
    COMMENT "protoc ${proto}"
    VERBATIM)
  list(APPEND generated_sources ${out}.pb.cc ${out}.grpc.pb.cc)
endforeach()

# Generated code: compiled without the project's warning flags, and its headers are SYSTEM so
# that code including them keeps -Wshadow etc. clean.
add_library(reacq_proto STATIC ${generated_sources})
target_include_directories(reacq_proto SYSTEM PUBLIC ${REACQ_PROTO_OUT})
target_link_libraries(reacq_proto PUBLIC protobuf::libprotobuf gRPC::grpc++)
set_target_properties(reacq_proto PROPERTIES POSITION_INDEPENDENT_CODE ON)

# For clients in other languages.
install(FILES reacq/v1/reacq.proto DESTINATION ${CMAKE_INSTALL_DATADIR}/reacq/proto/reacq/v1)
