/* QEMU 7.2 TCG plugin (API v1), after ../shared/tools/qemu-insn/insnwin.c: counts guest
 * instructions between the execution of a start marker and of one of up to 8 stop markers,
 * and keeps count, mean and max per stop marker (the scenario enters a different stop marker
 * per controller mode). Prints, per stop marker: windows, mean, max and the index (1-based,
 * over all windows) of the window that took the max.
 *   -plugin ./libinsnmodes.so,start=0xADDR,stop0=0xADDR,...,stop7=0xADDR
 * Thumb addresses are even (clear bit 0 of the symbol value). */
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <stddef.h>
#define EXPORT __attribute__((visibility("default")))
typedef uint64_t qemu_plugin_id_t;
struct qemu_plugin_tb;
extern void qemu_plugin_register_vcpu_tb_trans_cb(qemu_plugin_id_t, void (*)(qemu_plugin_id_t, struct qemu_plugin_tb *));
extern size_t qemu_plugin_tb_n_insns(const struct qemu_plugin_tb *);
extern uint64_t qemu_plugin_tb_vaddr(const struct qemu_plugin_tb *);
extern void qemu_plugin_register_vcpu_tb_exec_inline(struct qemu_plugin_tb *, int op, void *ptr, uint64_t imm);
extern void qemu_plugin_register_vcpu_tb_exec_cb(struct qemu_plugin_tb *, void (*)(unsigned int, void *), int flags, void *);
extern void qemu_plugin_register_atexit_cb(qemu_plugin_id_t, void (*)(qemu_plugin_id_t, void *), void *);
extern void qemu_plugin_outs(const char *);
EXPORT int qemu_plugin_version = 1;
#define NSTOP 8
static uint64_t total, start_addr, t0;
static int open_window;
static uint64_t stop_addr[NSTOP], windows[NSTOP], sum[NSTOP], maxw[NSTOP], max_at[NSTOP];
/* The 5 largest windows per stop marker (value, window index), largest first. */
#define TOP 5
static uint64_t top_v[NSTOP][TOP], top_at[NSTOP][TOP];
static uint64_t all_windows;
static void on_start(unsigned int vcpu, void *u) { t0 = total; open_window = 1; }
static void on_stop(unsigned int vcpu, void *u) {
    uintptr_t k = (uintptr_t)u;
    if (!open_window) return;
    open_window = 0;
    uint64_t d = total - t0;
    all_windows++;
    windows[k]++; sum[k] += d;
    if (d > maxw[k]) { maxw[k] = d; max_at[k] = all_windows; }
    for (int i = 0; i < TOP; i++) {
        if (d > top_v[k][i]) {
            for (int j = TOP - 1; j > i; j--) { top_v[k][j] = top_v[k][j - 1]; top_at[k][j] = top_at[k][j - 1]; }
            top_v[k][i] = d; top_at[k][i] = all_windows;
            break;
        }
    }
}
static void tb_trans(qemu_plugin_id_t id, struct qemu_plugin_tb *tb) {
    uint64_t pc = qemu_plugin_tb_vaddr(tb);
    if (pc == start_addr) qemu_plugin_register_vcpu_tb_exec_cb(tb, on_start, 0, NULL);
    for (uintptr_t k = 0; k < NSTOP; k++)
        if (stop_addr[k] && pc == stop_addr[k])
            qemu_plugin_register_vcpu_tb_exec_cb(tb, on_stop, 0, (void *)k);
    qemu_plugin_register_vcpu_tb_exec_inline(tb, 0, &total, qemu_plugin_tb_n_insns(tb));
}
static void at_exit(qemu_plugin_id_t id, void *p) {
    char b[200];
    for (int k = 0; k < NSTOP; k++) {
        if (!stop_addr[k]) continue;
        snprintf(b, sizeof b, "insns stop%d windows=%llu mean=%llu max=%llu max_at_window=%llu\n", k,
            (unsigned long long)windows[k], (unsigned long long)(windows[k] ? sum[k] / windows[k] : 0),
            (unsigned long long)maxw[k], (unsigned long long)max_at[k]);
        qemu_plugin_outs(b);
        int n = snprintf(b, sizeof b, "insns top%d", k);
        for (int i = 0; i < TOP && top_v[k][i]; i++)
            n += snprintf(b + n, sizeof b - n, " %llu@%llu", (unsigned long long)top_v[k][i], (unsigned long long)top_at[k][i]);
        snprintf(b + n, sizeof b - n, "\n");
        qemu_plugin_outs(b);
    }
    snprintf(b, sizeof b, "insns total=%llu\n", (unsigned long long)total);
    qemu_plugin_outs(b);
}
EXPORT int qemu_plugin_install(qemu_plugin_id_t id, const void *info, int argc, char **argv) {
    for (int i = 0; i < argc; i++) {
        if (!strncmp(argv[i], "start=", 6)) start_addr = strtoull(argv[i] + 6, NULL, 0);
        if (!strncmp(argv[i], "stop", 4) && argv[i][4] >= '0' && argv[i][4] < '0' + NSTOP && argv[i][5] == '=')
            stop_addr[argv[i][4] - '0'] = strtoull(argv[i] + 6, NULL, 0);
    }
    qemu_plugin_register_vcpu_tb_trans_cb(id, tb_trans);
    qemu_plugin_register_atexit_cb(id, at_exit, NULL);
    return 0;
}
