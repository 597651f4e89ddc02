/*
** bg_afile.c -- output files that appear whole or not at all (see bg_cli.h), and Graphviz.
**
** The temporary is made by mkstemp(3) in the destination's own folder ("DIR/.NAME.XXXXXX"), so
** it can never be a name someone prepared (mkstemp creates it exclusively) and the final
** rename(2) stays on one file system, where it is atomic.  Before that the destination is
** opened with O_NOFOLLOW: a symbolic link, a folder, a device or a pipe there is refused rather
** than replaced or written through.  Commit flushes, fsyncs, closes and renames; any failure on
** the way (and abort) unlinks the temporary.  Graphviz is run with posix_spawnp, not a shell,
** with the DOT text on a pipe into its standard input and the temporary's name as its output.
*/
#ifndef _POSIX_C_SOURCE
#define _POSIX_C_SOURCE 200809L
#endif
#define _DEFAULT_SOURCE   /* O_NOFOLLOW with glibc's strict headers */

#include "bg_cli.h"

#include <errno.h>
#include <fcntl.h>
#include <signal.h>
#include <spawn.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <sys/types.h>
#include <sys/wait.h>
#include <unistd.h>

extern char **environ;

struct bg_afile {
  char *path;   /* final name */
  char *tmp;    /* temporary in the same directory */
  FILE *f;      /* NULL once closed (or when a library writes by name) */
};

static void afile_destroy(bg_afile *af) {
  if (!af) return;
  if (af->f) fclose(af->f);
  bg_free(af->path);
  bg_free(af->tmp);
  bg_free(af);
}

/* 0 when path does not exist or is a regular file; otherwise a message and BG_EIO. */
static int check_destination(const char *path, char *err, size_t errlen) {
  struct stat st;
  int fd = open(path, O_RDONLY | O_NOFOLLOW | O_NONBLOCK | O_CLOEXEC);
  if (fd < 0) {
    if (errno == ENOENT) return 0;
    if (errno == ELOOP) return bg_cli_err(err, errlen, BG_EIO, "cannot write '%s': it is a symbolic link", path);
    if (lstat(path, &st) != 0) return errno == ENOENT ? 0 : bg_cli_err(err, errlen, BG_EIO, "cannot write '%s': %s", path, strerror(errno));
  } else {
    int rc = fstat(fd, &st);
    close(fd);
    if (rc != 0) return bg_cli_err(err, errlen, BG_EIO, "cannot write '%s': %s", path, strerror(errno));
  }
  if (S_ISDIR(st.st_mode)) return bg_cli_err(err, errlen, BG_EIO, "cannot write '%s': it is a directory", path);
  if (!S_ISREG(st.st_mode)) return bg_cli_err(err, errlen, BG_EIO, "cannot write '%s': not a regular file", path);
  return 0;
}

int bg_afile_open(bg_afile **out, const char *path, char *err, size_t errlen) {
  bg_afile *af;
  const char *base;
  size_t dirlen, n;
  int fd, rc;
  mode_t mask;
  if (!out) return BG_EARG;
  *out = NULL;
  if (!path || !*path) return bg_cli_err(err, errlen, BG_EARG, "empty output file name");
  dirlen = bg_cli_dirlen(path); /* includes the '/' */
  base = path + dirlen;
  if (!*base) return bg_cli_err(err, errlen, BG_EARG, "output path '%s' names a directory", path);
  if ((rc = check_destination(path, err, errlen))) return rc;
  af = bg_calloc(1, sizeof *af);
  if (!af) return bg_cli_err(err, errlen, BG_ENOMEM, "out of memory");
  af->path = bg_strdup(path);
  n = dirlen + 1 + strlen(base) + 8 + 1; /* dir "." base ".XXXXXX" NUL */
  af->tmp = bg_malloc(n);
  if (!af->path || !af->tmp) {
    afile_destroy(af);
    return bg_cli_err(err, errlen, BG_ENOMEM, "out of memory");
  }
  snprintf(af->tmp, n, "%.*s.%s.XXXXXX", (int)dirlen, path, base);
  fd = mkstemp(af->tmp);
  if (fd < 0) {
    rc = bg_cli_err(err, errlen, BG_EIO, "cannot create '%s': %s", path, strerror(errno));
    afile_destroy(af);
    return rc;
  }
  mask = umask(0);
  umask(mask);
  if (fchmod(fd, 0666 & ~mask) != 0 || !(af->f = fdopen(fd, "wb"))) {
    rc = bg_cli_err(err, errlen, BG_EIO, "cannot write '%s': %s", path, strerror(errno));
    close(fd);
    unlink(af->tmp);
    afile_destroy(af);
    return rc;
  }
  *out = af;
  return BG_OK;
}

int bg_afile_open_named(bg_afile **af, const char *path, char *err, size_t errlen) {
  int rc = bg_afile_open(af, path, err, errlen);
  if (rc) return rc;
  fclose((*af)->f);
  (*af)->f = NULL;
  return BG_OK;
}

FILE *bg_afile_stream(bg_afile *af) { return af ? af->f : NULL; }
const char *bg_afile_tmpname(const bg_afile *af) { return af ? af->tmp : NULL; }

void bg_afile_abort(bg_afile **af) {
  if (!af || !*af) return;
  if ((*af)->f) fclose((*af)->f);
  (*af)->f = NULL;
  unlink((*af)->tmp);
  afile_destroy(*af);
  *af = NULL;
}

int bg_afile_commit(bg_afile **afp, char *err, size_t errlen) {
  bg_afile *af;
  int e = 0;
  if (!afp || !*afp) return BG_EARG;
  af = *afp;
  if (af->f) {
    if (fflush(af->f) != 0 || ferror(af->f)) e = errno ? errno : EIO;
    if (!e && fsync(fileno(af->f)) != 0 && errno != EINVAL && errno != EROFS) e = errno;
    if (fclose(af->f) != 0 && !e) e = errno ? errno : EIO;
    af->f = NULL;
  }
  if (!e && rename(af->tmp, af->path) != 0) e = errno;
  if (e) {
    bg_cli_err(err, errlen, BG_EIO, "cannot write '%s': %s", af->path, strerror(e));
    bg_afile_abort(afp);
    return BG_EIO;
  }
  afile_destroy(af);
  *afp = NULL;
  return BG_OK;
}

/* ---- Graphviz -------------------------------------------------------------------------------- */

int bg_cli_dot_svg(const char *svg_path, int (*write_dot)(void *ud, FILE *dot), void *ud, char *err,
                   size_t errlen) {
  bg_afile *af;
  int fds[2], rc, status = 0;
  pid_t pid;
  posix_spawn_file_actions_t fa;
  if ((rc = bg_afile_open_named(&af, svg_path, err, errlen))) return rc;
  if (pipe(fds) != 0) {
    bg_afile_abort(&af);
    return bg_cli_err(err, errlen, BG_EIO, "cannot run Graphviz 'dot': %s", strerror(errno));
  }
  char *argv[] = {"dot", "-Tsvg", "-o", (char *)bg_afile_tmpname(af), NULL};
  posix_spawn_file_actions_init(&fa);
  posix_spawn_file_actions_adddup2(&fa, fds[0], 0);
  posix_spawn_file_actions_addclose(&fa, fds[0]);
  posix_spawn_file_actions_addclose(&fa, fds[1]);
  rc = posix_spawnp(&pid, "dot", &fa, NULL, argv, environ);
  posix_spawn_file_actions_destroy(&fa);
  close(fds[0]);
  if (rc != 0) {
    close(fds[1]);
    bg_afile_abort(&af);
    return bg_cli_err(err, errlen, BG_EIO, "cannot run Graphviz 'dot' (is graphviz installed?)");
  }
  void (*old)(int) = signal(SIGPIPE, SIG_IGN);
  FILE *p = fdopen(fds[1], "w");
  int wrc = p ? write_dot(ud, p) : BG_ENOMEM;
  if (p) {
    if (fclose(p) != 0 && !wrc) wrc = BG_EIO;
  } else {
    close(fds[1]);
  }
  signal(SIGPIPE, old);
  while (waitpid(pid, &status, 0) < 0 && errno == EINTR) {
  }
  if (wrc || !WIFEXITED(status) || WEXITSTATUS(status) != 0) {
    bg_afile_abort(&af);
    if (wrc) return bg_cli_err(err, errlen, wrc, "cannot write the graph of '%s'", svg_path);
    return bg_cli_err(err, errlen, BG_EIO, "Graphviz 'dot' failed (is graphviz installed?)");
  }
  return bg_afile_commit(&af, err, errlen);
}
