# Writes the web page into a C++ source as a raw string, so the daemon needs no file at run time.
file(READ ${IN} PAGE)
file(WRITE ${OUT} "// Generated from firmware/web/index.html; do not edit.\nnamespace ranged {\nconst char* http_page_html() {\n    return R\"RANGEDPAGE(${PAGE})RANGEDPAGE\";\n}\n}  // namespace ranged\n")
