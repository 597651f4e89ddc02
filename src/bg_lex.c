/*
** bg_lex.c -- the lexer (see bg_lex.h).  A hand-written scanner over the NUL-terminated source:
** one token of lookahead in lx->tok, positions counted as it goes.  Character classes come from
** one table (ASCII, independent of the locale), so the name loop is a load and a test a byte.
*/
#include "bg_lex.h"

#include <stddef.h>
#include <stdlib.h>
#include <string.h>

enum { C_ALPHA = 1, C_DIGIT = 2 };   /* C_ALPHA includes '_' */

static const unsigned char cclass[256] = {
    ['_'] = C_ALPHA,
#define R(c) [c] = C_ALPHA, [c + 32] = C_ALPHA
    R('A'), R('B'), R('C'), R('D'), R('E'), R('F'), R('G'), R('H'), R('I'), R('J'), R('K'), R('L'), R('M'),
    R('N'), R('O'), R('P'), R('Q'), R('R'), R('S'), R('T'), R('U'), R('V'), R('W'), R('X'), R('Y'), R('Z'),
#undef R
    ['0'] = C_DIGIT, ['1'] = C_DIGIT, ['2'] = C_DIGIT, ['3'] = C_DIGIT, ['4'] = C_DIGIT,
    ['5'] = C_DIGIT, ['6'] = C_DIGIT, ['7'] = C_DIGIT, ['8'] = C_DIGIT, ['9'] = C_DIGIT,
};

#define IS_NAME0(c) (cclass[(unsigned char)(c)] & C_ALPHA)
#define IS_NAME(c) (cclass[(unsigned char)(c)] != 0)
#define IS_DIGIT(c) (cclass[(unsigned char)(c)] & C_DIGIT)
/* A line ends at LF, at CR LF (the CR is skipped as a blank) and at a lone CR (old Mac files). */
#define IS_EOL(c) ((c) == '\n' || (c) == '\r')

/* Bytes of the line end at p: 2 for CR LF, else 1. */
static int eol_len(const char *p) { return p[0] == '\r' && p[1] == '\n' ? 2 : 1; }

void bg_lex_init(bg_lexer *lx, const char *file, const char *text) {
  memset(lx, 0, sizeof *lx);
  lx->text = lx->p = text;
  lx->file = file;
  lx->line = 1;
  lx->line_start = text;
  bg_lex_next(lx);
}

static void set_tok(bg_lexer *lx, bg_tok_kind k, const char *start, int len) {
  lx->tok.why = NULL;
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
    while (*p == ' ' || *p == '\t' || (*p == '\r' && p[1] == '\n')) p++;
    if (*p == '#') {
      while (*p && !IS_EOL(*p)) p++;
      continue;
    }
    if (*p == '\\' && IS_EOL(p[1])) {   /* explicit line continuation */
      p += 1 + eol_len(p + 1);
      lx->line++;
      lx->line_start = p;
      continue;
    }
    if (IS_EOL(*p) && lx->paren > 0) {
      p += eol_len(p);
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
  if (IS_EOL(*p)) {
    set_tok(lx, TK_NEWLINE, s, 1);
    lx->p = p + eol_len(p);
    lx->line++;
    lx->line_start = lx->p;
    return;
  }
  if (IS_NAME0(*p)) {
    while (IS_NAME(*p) || (*p == '.' && IS_NAME(p[1]))) p++;
    set_tok(lx, TK_NAME, s, (int)(p - s));
    lx->p = p;
    return;
  }
  if (IS_DIGIT(*p) || (*p == '.' && IS_DIGIT(p[1]))) {
    /* number := DIGITS ['.' [DIGITS]] [EXP] | '.' DIGITS [EXP],  EXP := ('e' | 'E') ['+' | '-'] DIGITS:
    ** decimal only; strtod, which also reads hexadecimal, must end where the decimal form ends */
    const char *q = p;
    while (IS_DIGIT(*q)) q++;
    if (*q == '.')
      for (q++; IS_DIGIT(*q); q++) {}
    if ((*q == 'e' || *q == 'E') && (IS_DIGIT(q[1]) || ((q[1] == '+' || q[1] == '-') && IS_DIGIT(q[2]))))
      for (q += 2; IS_DIGIT(*q); q++) {}
    char *end;
    double v = strtod(p, &end);
    /* a number followed directly by letters (other than a unit after a space) is malformed */
    if (IS_NAME0(*q) || end != q) {
      while (IS_NAME(*q) || *q == '.') q++;
      set_tok(lx, TK_ERROR, s, (int)(q - s));
      if (p[0] == '0' && (p[1] == 'x' || p[1] == 'X'))
        lx->tok.why = "numbers are decimal (hexadecimal is not part of the language): write it in decimal";
      lx->p = q;
      return;
    }
    set_tok(lx, TK_NUMBER, s, (int)(end - s));
    lx->tok.num = v;
    lx->p = end;
    return;
  }
  if (*p == '"') {
    p++;
    while (*p && *p != '"' && !IS_EOL(*p)) p++;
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

const char *bg_lex_rest_of_line(bg_lexer *lx, size_t *len) {
  const char *s = lx->tok.start;
  *len = 0;
  if (lx->tok.kind == TK_NEWLINE || lx->tok.kind == TK_EOF) return s;
  if (lx->tok.kind == TK_STRING) s--;   /* keep the quote for error messages */
  const char *e = s;
  while (*e && !IS_EOL(*e) && *e != '#') e++;
  const char *t = e;
  while (t > s && (t[-1] == ' ' || t[-1] == '\t' || t[-1] == '\r')) t--;
  *len = (size_t)(t - s);
  lx->p = e;
  lx->paren = 0;
  bg_lex_next(lx);
  return s;
}
