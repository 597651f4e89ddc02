/*
** bg_lex.h -- the lexer: .bg text -> tokens, the first stage of the pipeline.
**
** Tokens carry their source position (1-based line and column).  Newlines are tokens, except
** inside parentheses, so a statement continues while a '(' is open; inside '[' they separate
** matrix rows.  A line ends at LF, CR LF or a lone CR.  '#' comments run to the end of the
** line.  Names may contain dots (rear.arm_l.W, T.1).  Numbers are decimal.
*/
#ifndef BG_LEX_H
#define BG_LEX_H

#include "bg_err.h"

typedef enum {
  TK_EOF, TK_NEWLINE, TK_NAME, TK_NUMBER, TK_STRING, TK_ARROW, TK_OP, TK_ERROR
} bg_tok_kind;

typedef struct {
  bg_tok_kind kind;
  const char *start;   /* into the source text */
  int len;
  double num;
  int op;              /* TK_OP: the character, or 'l' for <=, 'g' for >= */
  const char *why;     /* TK_ERROR: what is wrong with it, or NULL */
  bg_loc loc;
} bg_token;

typedef struct {
  const char *text, *p;
  const char *file;
  int line;
  const char *line_start;
  int paren;           /* depth of '(' */
  bg_token tok;        /* current token */
} bg_lexer;

void bg_lex_init(bg_lexer *lx, const char *file, const char *text);
void bg_lex_next(bg_lexer *lx);    /* advance lx->tok */
/* The raw rest of the current line from the current token (comment stripped, trimmed), as a
** span of the source text: returns its start and sets *len; advances to the newline. */
const char *bg_lex_rest_of_line(bg_lexer *lx, size_t *len);

#endif
