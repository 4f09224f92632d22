# client/planner: reacq-plan, natural-language commands grounded against the server's objects.
# The language library (parsing + grounding) has no gRPC dependency, so that the planner
# corpus test (tests/client) runs on it directly.
# Link Grammar (the English parser) and WordNet (the lexicon): Debian's liblink-grammar-dev,
# link-grammar-dictionaries-en, wordnet-dev and wordnet-base (scripts/install-deps.sh).
find_package(PkgConfig REQUIRED)
pkg_check_modules(LINK_GRAMMAR REQUIRED IMPORTED_TARGET link-grammar)
find_path(WORDNET_INCLUDE_DIR wn.h REQUIRED)
find_library(WORDNET_LIBRARY NAMES wordnet REQUIRED)
reacq_library(reacq_planner SOURCES language.cc grounding.cc plan.cc lexicon.cc syntax.cc
  DEPS reacq_common)
target_link_libraries(reacq_planner PRIVATE PkgConfig::LINK_GRAMMAR ${WORDNET_LIBRARY})
target_include_directories(reacq_planner PRIVATE ${WORDNET_INCLUDE_DIR})

if(TARGET reacq_proto)
  find_package(nlohmann_json 3 REQUIRED)
  reacq_program(reacq-plan SOURCES plan_main.cc
    DEPS reacq_planner reacq_proto reacq_client_common nlohmann_json::nlohmann_json Threads::Threads)
endif()
