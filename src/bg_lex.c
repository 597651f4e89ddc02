/*
** bg_lex.c -- the lexer (see bg_lex.h).  A hand-written scanner over the NUL-terminated source:
** one token of lookahead in lx->tok, positions counted as it goes.
*/
#include "bg_lex.h"

#include <ctype.h>
#include <stdlib.h>
#include <string.h>

void bg_lex_init(bg_lexer *lx, const char *file, const char *text) {
  memset(lx, 0, sizeof *lx);
  lx->text = lx->p = text;
  lx->file = file;
  lx->line = 1;
  lx->line_start = text;
  bg_lex_next(lx);
}

static void set_tok(bg_lexer *lx, bg_tok_kind k, const char *start, int len) {
  lx->tok.kind = k;
  lx->tok.start = start;
  lx->tok.len = len;
  lx->tok.loc.file = lx->file;
  lx->tok.loc.line = lx->line;
  lx->tok.loc.col = (int)(start - lx->line_start) + 1;
}

void bg_lex_next(bg_lexer *lx) {
  const char *p = lx->p;
  for (;;) {
    while (*p == ' ' || *p == '\t' || *p == '\r') p++;
    if (*p == '#') {
      while (*p && *p != '\n') p++;
      continue;
    }
    if (*p == '\\' && p[1] == '\n') {   /* explicit line continuation */
      p += 2;
      lx->line++;
      lx->line_start = p;
      continue;
    }
    if (*p == '\n' && lx->paren > 0) {
      p++;
      lx->line++;
      lx->line_start = p;
      continue;
    }
    break;
  }
  const char *s = p;
  if (*p == 0) {
    set_tok(lx, TK_EOF, s, 0);
    lx->p = p;
    return;
  }
  if (*p == '\n') {
    set_tok(lx, TK_NEWLINE, s, 1);
    lx->p = p + 1;
    lx->line++;
    lx->line_start = lx->p;
    return;
  }
  if (isalpha((unsigned char)*p) || *p == '_') {
    while (isalnum((unsigned char)*p) || *p == '_' ||
           (*p == '.' && (isalnum((unsigned char)p[1]) || p[1] == '_')))
      p++;
    set_tok(lx, TK_NAME, s, (int)(p - s));
    lx->p = p;
    return;
  }
  if (isdigit((unsigned char)*p) || (*p == '.' && isdigit((unsigned char)p[1]))) {
    char *end;
    double v = strtod(p, &end);
    /* a number followed directly by letters (other than a unit after a space) is malformed */
    if (isalpha((unsigned char)*end) || *end == '_') {
      while (isalnum((unsigned char)*end) || *end == '_' || *end == '.') end++;
      set_tok(lx, TK_ERROR, s, (int)(end - s));
      lx->p = end;
      return;
    }
    set_tok(lx, TK_NUMBER, s, (int)(end - s));
    lx->tok.num = v;
    lx->p = end;
    return;
  }
  if (*p == '"') {
    p++;
    while (*p && *p != '"' && *p != '\n') p++;
    if (*p != '"') {
      set_tok(lx, TK_ERROR, s, (int)(p - s));
      lx->p = p;
      return;
    }
    set_tok(lx, TK_STRING, s + 1, (int)(p - s - 1));
    lx->p = p + 1;
    return;
  }
  if (p[0] == '-' && p[1] == '>') {
    set_tok(lx, TK_ARROW, s, 2);
    lx->p = p + 2;
    return;
  }
  if ((p[0] == '<' || p[0] == '>') && p[1] == '=') {
    set_tok(lx, TK_OP, s, 2);
    lx->tok.op = p[0] == '<' ? 'l' : 'g';
    lx->p = p + 2;
    return;
  }
  if (strchr("+-*/^()[],;=:<>", *p)) {
    set_tok(lx, TK_OP, s, 1);
    lx->tok.op = *p;
    if (*p == '(') lx->paren++;
    if (*p == ')' && lx->paren > 0) lx->paren--;
    lx->p = p + 1;
    return;
  }
  set_tok(lx, TK_ERROR, s, 1);
  lx->p = p + 1;
}

char *bg_lex_rest_of_line(bg_lexer *lx) {
  const char *s = lx->tok.start;
  if (lx->tok.kind == TK_NEWLINE || lx->tok.kind == TK_EOF) return bg_strdup("");
  if (lx->tok.kind == TK_STRING) s--;   /* keep the quote for error messages */
  const char *e = s;
  while (*e && *e != '\n' && *e != '#') e++;
  const char *t = e;
  while (t > s && (t[-1] == ' ' || t[-1] == '\t' || t[-1] == '\r')) t--;
  char *r = bg_strndup(s, (size_t)(t - s));
  lx->p = e;
  lx->paren = 0;
  bg_lex_next(lx);
  return r;
}
