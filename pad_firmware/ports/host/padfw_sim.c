/* padfw-sim: the pad firmware's core on the plant model, Modbus RTU on a pseudo-terminal.
 *
 *   padfw-sim [--time-scale N] [--ambient-c T] [--port DEV] [--baud B] [--seed S]
 *             [--emulate-line] [--exit-with-parent]
 *
 * Prints the serial device path as the FIRST line of stdout (flushed), then runs until SIGTERM
 * or SIGINT and exits 0. Simulated time runs N times faster than real time; Modbus timing and
 * the heartbeat watchdog stay in real time. --port attaches to an existing serial device
 * instead of creating a pty. --emulate-line delays every reply by the time its request and
 * itself would take on a real line at --baud (a pty moves bytes instantly). */
#include <errno.h>
#include <fcntl.h>
#include <poll.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <termios.h>
#include <time.h>
#include <unistd.h>

#include "host_hal.h"

static volatile sig_atomic_t g_stop = 0;

static void on_signal(int sig) {
    (void)sig;
    g_stop = 1;
}

static double mono_s(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + (double)ts.tv_nsec * 1e-9;
}

static speed_t baud_const(uint32_t baud) {
    switch (baud) {
    case 9600: return B9600;
    case 19200: return B19200;
    case 38400: return B38400;
    case 57600: return B57600;
    case 230400: return B230400;
    default: return B115200;
    }
}

static int make_raw(int fd, uint32_t baud) {
    struct termios tio;
    if (tcgetattr(fd, &tio) != 0) {
        return -1;
    }
    cfmakeraw(&tio);
    tio.c_cflag |= CLOCAL | CREAD;
    tio.c_cc[VMIN] = 0;
    tio.c_cc[VTIME] = 0;
    cfsetispeed(&tio, baud_const(baud));
    cfsetospeed(&tio, baud_const(baud));
    return tcsetattr(fd, TCSANOW, &tio);
}

static void usage(FILE *f) {
    fprintf(f, "usage: padfw-sim [--time-scale N] [--ambient-c T] [--port DEV] [--baud B] [--seed S] "
               "[--emulate-line] [--exit-with-parent]\n"
               "  Runs the tland pad firmware on a Peltier plant model; Modbus RTU (unit 1) on a new\n"
               "  pseudo-terminal whose path is the first line of stdout, or on DEV with --port.\n"
               "  --time-scale N   simulated seconds per real second (0.1..1000, default 1)\n"
               "  --ambient-c T    air and ground temperature at start, degC (default 20)\n"
               "  --baud B         line speed for RTU timing (default 115200)\n"
               "  --emulate-line   delay replies by their time on a real line at B baud\n"
               "  --exit-with-parent  stop when the process that started us dies (even by SIGKILL)\n"
               "  Stops cleanly on SIGTERM / SIGINT.\n");
}

int main(int argc, char **argv) {
    double time_scale = 1.0;
    float ambient_c = 20.0f;
    const char *port = NULL;
    uint32_t baud = 115200;
    uint32_t seed = 1;
    int emulate_line = 0;
    int exit_with_parent = 0;
    for (int i = 1; i < argc; i++) {
        const char *a = argv[i];
        const char *v = i + 1 < argc ? argv[i + 1] : NULL;
        if (strcmp(a, "--help") == 0 || strcmp(a, "-h") == 0) {
            usage(stdout);
            return 0;
        } else if (strcmp(a, "--emulate-line") == 0) {
            emulate_line = 1;
        } else if (strcmp(a, "--exit-with-parent") == 0) {
            exit_with_parent = 1;
        } else if (v != NULL && strcmp(a, "--time-scale") == 0) {
            time_scale = strtod(v, NULL);
            i++;
        } else if (v != NULL && strcmp(a, "--ambient-c") == 0) {
            ambient_c = strtof(v, NULL);
            i++;
        } else if (v != NULL && strcmp(a, "--port") == 0) {
            port = v;
            i++;
        } else if (v != NULL && strcmp(a, "--baud") == 0) {
            baud = (uint32_t)strtoul(v, NULL, 10);
            i++;
        } else if (v != NULL && strcmp(a, "--seed") == 0) {
            seed = (uint32_t)strtoul(v, NULL, 10);
            i++;
        } else {
            fprintf(stderr, "padfw-sim: unknown or incomplete option %s\n", a);
            usage(stderr);
            return 2;
        }
    }
    if (!(time_scale >= 0.1 && time_scale <= 1000.0) || !(ambient_c >= -40.0f && ambient_c <= 60.0f) ||
        baud == 0u) {
        fprintf(stderr, "padfw-sim: --time-scale must be 0.1..1000, --ambient-c -40..60, --baud > 0\n");
        return 2;
    }

    int fd = -1;
    int slave_fd = -1;
    char path[256];
    if (port != NULL) {
        fd = open(port, O_RDWR | O_NOCTTY | O_NONBLOCK);
        if (fd < 0 || make_raw(fd, baud) != 0) {
            fprintf(stderr, "padfw-sim: cannot open %s: %s\n", port, strerror(errno));
            return 1;
        }
        snprintf(path, sizeof path, "%s", port);
    } else {
        fd = posix_openpt(O_RDWR | O_NOCTTY);
        if (fd < 0 || grantpt(fd) != 0 || unlockpt(fd) != 0 || ptsname(fd) == NULL) {
            fprintf(stderr, "padfw-sim: cannot create a pseudo-terminal: %s\n", strerror(errno));
            return 1;
        }
        snprintf(path, sizeof path, "%s", ptsname(fd));
        /* Hold the slave open ourselves: otherwise the master reads EIO whenever no client is
         * connected, and the line settings would reset between clients. */
        slave_fd = open(path, O_RDWR | O_NOCTTY);
        if (slave_fd < 0 || make_raw(slave_fd, baud) != 0) {
            fprintf(stderr, "padfw-sim: cannot configure %s: %s\n", path, strerror(errno));
            return 1;
        }
        fcntl(fd, F_SETFL, fcntl(fd, F_GETFL) | O_NONBLOCK);
    }

    static host_t h; /* large: keep it off the stack */
    if (host_init(&h, ambient_c, seed, fd, true) != PAD_OK) {
        fprintf(stderr, "padfw-sim: firmware init failed\n");
        return 1;
    }
    h.time_scale = time_scale;
    h.baud = baud;
    h.emulate_line = emulate_line != 0;
    h.pad.mb.rtu.t15_us = mb_rtu_t15_us(baud);
    h.pad.mb.rtu.t35_us = mb_rtu_t35_us(baud);

    struct sigaction sa;
    memset(&sa, 0, sizeof sa);
    sa.sa_handler = on_signal;
    sigaction(SIGTERM, &sa, NULL);
    sigaction(SIGINT, &sa, NULL);
    signal(SIGPIPE, SIG_IGN);

    printf("%s\n", path);
    fflush(stdout);
    fprintf(stderr, "padfw-sim: firmware %s on %s, unit %u, time scale %.1f, ambient %.1f C\n", h.pad.ident.revision,
            path, (unsigned)h.pad.mb.unit, time_scale, (double)ambient_c);

    /* A supervisor killed with SIGKILL cannot stop us; its death shows as a new parent pid.
     * Polled in the loop (which wakes at least every 20 ms) rather than PR_SET_PDEATHSIG, which
     * fires when the forking *thread* exits and so would kill us under a threaded supervisor. */
    const pid_t parent_pid = getppid();
    double last = mono_s();
    while (!g_stop) {
        if (exit_with_parent && getppid() != parent_pid) {
            fprintf(stderr, "padfw-sim: parent %ld is gone, stopping\n", (long)parent_pid);
            break;
        }
        /* Sleep until bytes arrive, a frame's t3.5 expires, or the next control tick is due. */
        const uint32_t now_us = h.hal.bus_clock_us(h.hal.arg);
        double wait_s = 0.02;
        const uint32_t pending_us = mb_rtu_pending_us(&h.pad.mb.rtu, now_us);
        if (h.pad.mb.rtu.len > 0u) {
            wait_s = (double)pending_us * 1e-6;
        }
        const double tick_in_s = ((double)(int32_t)(h.pad.next_tick_ms - h.hal.clock_ms(h.hal.arg)) * 1e-3) / h.time_scale;
        if (tick_in_s < wait_s) {
            wait_s = tick_in_s > 0.0 ? tick_in_s : 0.0;
        }
        struct pollfd pfd = {fd, POLLIN, 0};
        struct timespec ts = {(time_t)wait_s, (long)((wait_s - (double)(time_t)wait_s) * 1e9)};
        const int pr = ppoll(&pfd, 1, &ts, NULL);
        if (pr < 0 && errno != EINTR) {
            fprintf(stderr, "padfw-sim: poll: %s\n", strerror(errno));
            break;
        }
        const double now = mono_s();
        double real_dt = now - last;
        last = now;
        if (real_dt > 1.0) {
            real_dt = 1.0; /* stalled (suspended): do not try to catch up more than a second */
        }
        host_advance(&h, real_dt * h.time_scale);
        pad_poll_bus(&h.pad);
    }
    /* Outputs off on the way out, as a board would on reset. */
    for (uint8_t i = 0; i < PAD_CHANNELS; i++) {
        h.hal.pwm_set(h.hal.arg, i, 0);
    }
    if (slave_fd >= 0) {
        close(slave_fd);
    }
    close(fd);
    fprintf(stderr, "padfw-sim: stopped\n");
    return 0;
}
