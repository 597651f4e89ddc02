# Turn the design page of `ctba serve` into a C table: ctba_web_assets[] = {path, type, data, len}.
# SRC is web/src (the page's own files), VENDOR the plotting library's dist folder, installed
# into the build by `npm ci` from web/package-lock.json.
set(assets
  "/|text/html|${SRC}/index.html"
  "/app.js|text/javascript|${SRC}/app.js"
  "/style.css|text/css|${SRC}/style.css"
  "/assets/uPlot.iife.min.js|text/javascript|${VENDOR}/uPlot.iife.min.js"
  "/assets/uPlot.min.css|text/css|${VENDOR}/uPlot.min.css")
set(body "/* generated from web/ and the page's npm packages: do not edit */\n#include \"ctba_serve.h\"\n")
set(table "")
string(ASCII 59 SEMI)
set(i 0)
foreach(a ${assets})
  string(REPLACE "|" ";" parts "${a}")
  list(GET parts 0 path)
  list(GET parts 1 type)
  list(GET parts 2 file)
  if(NOT EXISTS "${file}")
    message(FATAL_ERROR "embed_web: ${file} is missing (run npm ci in the build's web folder)")
  endif()
  file(READ "${file}" hex HEX)
  file(SIZE "${file}" len)
  string(REGEX REPLACE "([0-9a-f][0-9a-f])" "0x\\1," hex "${hex}")
  string(APPEND body "static const unsigned char a${i}[] = {${hex}0x00};\n")
  string(APPEND table "  {\"${path}\", \"${type}${SEMI} charset=utf-8\", a${i}, ${len}},\n")
  math(EXPR i "${i}+1")
endforeach()
string(APPEND body "const ctba_web_asset ctba_web_assets[] = {\n${table}  {NULL, NULL, NULL, 0}\n};\n")
file(WRITE ${OUT}.tmp "${body}")
file(RENAME ${OUT}.tmp ${OUT})
