# Writes the schema JSON into a C++ source as a raw string, so the daemon needs no file at run time.
file(READ ${IN} SCHEMA)
file(WRITE ${OUT} "// Generated from firmware/schema/config.json; do not edit.\n#include \"config/config.hpp\"\nnamespace ranged {\nconst char* config_schema_json() {\n    return R\"RANGEDSCHEMA(${SCHEMA})RANGEDSCHEMA\";\n}\n}  // namespace ranged\n")
